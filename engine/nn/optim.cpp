#include "nn/optim.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "nn/kernels.h"
#include "nn/op_util.h"
#include "nn/parallel.h"

namespace iwm::nn {

Adam::Adam(const AdamConfig& config) : config_(config) {
  IWM_CHECK(config.beta1 >= 0 && config.beta1 < 1 && config.beta2 >= 0 && config.beta2 < 1,
            "nn.adam: betas must be in [0, 1) (got ", config.beta1, ", ", config.beta2, ")");
  IWM_CHECK(config.eps > 0, "nn.adam: eps must be > 0 (got ", config.eps, ")");
}

int Adam::AddGroup(const ParameterSet& params, float lr) {
  IWM_CHECK(lr >= 0 && std::isfinite(lr), "nn.adam: learning rate ", lr,
            " (expected a finite number >= 0)");
  for (const auto& [n, p] : params.items()) {
    for (const Slot& s : slots_) {
      IWM_CHECK(s.param != p, "nn.adam: parameter '", n, "' is already in a group (as '", s.name,
                "')");
    }
  }
  const Group g{lr, slots_.size(), params.size()};
  for (const auto& [n, p] : params.items()) {
    slots_.push_back(Slot{p, n, moments_.size()});
    moments_.Resize(moments_.size() + static_cast<size_t>(p->value.size()));
  }
  groups_.push_back(g);
  return static_cast<int>(groups_.size()) - 1;
}

void Adam::SetLr(int group, float lr) {
  IWM_CHECK(group >= 0 && group < num_groups(), "nn.adam: no group ", group, " (expected 0..",
            num_groups() - 1, ")");
  IWM_CHECK(lr >= 0 && std::isfinite(lr), "nn.adam: learning rate ", lr,
            " (expected a finite number >= 0)");
  groups_[group].lr = lr;
}

float Adam::lr(int group) const {
  IWM_CHECK(group >= 0 && group < num_groups(), "nn.adam: no group ", group);
  return groups_[group].lr;
}

void AdamStep(AdamMoments& st, double beta1, double beta2, float eps, float coef,
              const std::vector<AdamSpan>& spans) {
  st.step += 1;
  const AdamStepScale scale(beta1, beta2, eps, st.step);
  // Each part of the moment range walks the spans overlapping it.
  ParallelParts(int64_t(st.size()), 65536, [&](int, int64_t e0, int64_t e1) {
    for (const AdamSpan& sp : spans) {
      const int64_t lo = std::max(e0, int64_t(sp.first)) - int64_t(sp.first);
      const int64_t hi = std::min(e1, int64_t(sp.first) + sp.n) - int64_t(sp.first);
      if (lo >= hi) continue;
      AdamUpdate(scale, sp.lr, coef, sp.grad, st.m.data() + sp.first, st.v.data() + sp.first,
                 sp.value, lo, hi);
    }
  });
}

void Adam::Step() {
  for (const Slot& s : slots_) {
    if (!s.param->grad.AllFinite()) Fail("nn.adam: non-finite gradient in '", s.name, "'");
  }
  spans_.clear();
  for (const Group& g : groups_) {
    for (size_t i = g.first_slot; i < g.first_slot + g.num_slots; ++i) {
      const Slot& s = slots_[i];
      spans_.push_back(
          {s.param->value.data(), s.param->grad.data(), s.offset, s.param->value.size(), g.lr});
    }
  }
  AdamStep(moments_, config_.beta1, config_.beta2, config_.eps, 1.0f, spans_);
}

void Adam::ZeroGrad() {
  for (Slot& s : slots_) s.param->grad.SetZero();
}

float GradNorm(const ParameterSet& params) {
  double sum = 0.0;
  for (const auto& item : params.items()) {
    sum += SquaredNorm(item.second->grad.data(), item.second->grad.size());
  }
  return static_cast<float>(std::sqrt(sum));
}

float ClipGradNorm(const ParameterSet& params, float max_norm) {
  IWM_CHECK(max_norm > 0, "nn.clip_grad_norm: max norm must be > 0 (got ", max_norm, ")");
  const float norm = GradNorm(params);
  const float coef = ClipCoef(norm, max_norm);
  if (coef < 1.0f) {
    for (const auto& item : params.items()) item.second->grad.flat() *= coef;
  }
  return norm;
}

namespace {
void CheckMatch(const ParameterSet& a, const ParameterSet& b, const char* fname) {
  IWM_CHECK(a.size() == b.size(), "nn.", fname, ": sets have ", a.size(), " and ", b.size(),
            " parameters (expected equal)");
  for (size_t i = 0; i < a.size(); ++i) {
    IWM_CHECK(a.name(i) == b.name(i), "nn.", fname, ": parameter ", i, " is '", a.name(i),
              "' in the target and '", b.name(i), "' in the source");
    IWM_CHECK(a[i].value.SameShape(b[i].value), "nn.", fname, ": '", a.name(i), "' has shape ",
              a[i].value.ShapeString(), " in the target (expected ", b[i].value.ShapeString(), ")");
  }
}
}  // namespace

void PolyakUpdate(const ParameterSet& target, const ParameterSet& source, float tau) {
  CheckMatch(target, source, "polyak");
  IWM_CHECK(tau >= 0 && tau <= 1, "nn.polyak: tau ", tau, " out of range (expected [0, 1])");
  for (size_t i = 0; i < target.size(); ++i) {
    PolyakAverage(target[i].value.data(), source[i].value.data(), target[i].value.size(), tau);
  }
}

}  // namespace iwm::nn
