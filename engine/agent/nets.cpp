#include "agent/nets.h"

#include <cmath>

#include "core/error.h"
#include "core/rng.h"

namespace iwm::agent {

// ---------------- ParamStore ----------------
int ParamStore::Add(const std::string& name, std::vector<int64_t> shape, int group) {
  IWM_CHECK(value_.empty(), "ParamStore: Add after Allocate (", name, ")");
  ParamInfo p;
  p.name = name;
  p.size = 1;
  for (int64_t d : shape) p.size *= static_cast<size_t>(d);
  p.shape = std::move(shape);
  p.offset = total_;
  p.group = group;
  total_ += p.size;
  params_.push_back(std::move(p));
  return static_cast<int>(params_.size()) - 1;
}

void ParamStore::Allocate() {
  value_.assign(total_, 0.0f);
  grad_.assign(total_, 0.0f);
}

void ParamStore::ZeroGrad() { std::fill(grad_.begin(), grad_.end(), 0.0f); }

int ParamStore::Find(const std::string& name) const {
  for (size_t i = 0; i < params_.size(); ++i)
    if (params_[i].name == name) return static_cast<int>(i);
  return -1;
}

// ---------------- kernels ----------------
float Mish(float x) {
  const float sp = x > 20.0f ? x : std::log1p(std::exp(x));
  return x * std::tanh(sp);
}

float MishGrad(float x) {
  const float sp = x > 20.0f ? x : std::log1p(std::exp(x));
  const float t = std::tanh(sp);
  const float sig = 1.0f / (1.0f + std::exp(-x));
  return t + x * (1.0f - t * t) * sig;
}

void SimNormRows(float* x, int64_t n, int g) {
  for (int64_t s = 0; s < n; s += g) {
    float* v = x + s;
    float m = v[0];
    for (int j = 1; j < g; ++j) m = std::max(m, v[j]);
    float z = 0.0f;
    for (int j = 0; j < g; ++j) { v[j] = std::exp(v[j] - m); z += v[j]; }
    const float inv = 1.0f / z;
    for (int j = 0; j < g; ++j) v[j] *= inv;
  }
}

void SimNormBackward(const float* y, float* dy, int64_t n, int g) {
  for (int64_t s = 0; s < n; s += g) {
    float dot = 0.0f;
    for (int j = 0; j < g; ++j) dot += dy[s + j] * y[s + j];
    for (int j = 0; j < g; ++j) dy[s + j] = y[s + j] * (dy[s + j] - dot);
  }
}

void DropoutMask(Rng& rng, float p, Mat* m) {
  const float keep = 1.0f / (1.0f - p);
  float* d = m->data();
  const int64_t n = m->size();
  for (int64_t i = 0; i < n; ++i) d[i] = rng.UniformF() < p ? 0.0f : keep;
}

// ---------------- Mlp ----------------
Mat& MlpCache::Input(int n, int in) {
  // Sized once for the deepest Mlp, so references to a[0] survive Forward.
  if (a.size() < kMaxLayers + 1) a.resize(kMaxLayers + 1);
  a[0].resize(n, in);
  return a[0];
}

void Mlp::Create(ParamStore* store, const std::string& prefix, std::vector<LayerSpec> layers,
                 int simnorm_dim, int group) {
  store_ = store;
  layers_ = std::move(layers);
  IWM_CHECK(layers_.size() <= size_t(MlpCache::kMaxLayers), "Mlp: too many layers");
  simnorm_dim_ = simnorm_dim;
  ids_.clear();
  for (size_t i = 0; i < layers_.size(); ++i) {
    const LayerSpec& l = layers_[i];
    const std::string p = prefix + std::to_string(i) + ".";
    Ids id;
    id.w = store->Add(p + "weight", {l.out, l.in}, group);
    id.b = store->Add(p + "bias", {l.out}, group);
    if (l.ln) {
      id.g = store->Add(p + "ln.weight", {l.out}, group);
      id.beta = store->Add(p + "ln.bias", {l.out}, group);
    }
    ids_.push_back(id);
  }
}

void Mlp::Init(Rng& rng, bool zero_last) {
  for (size_t i = 0; i < layers_.size(); ++i) {
    const LayerSpec& l = layers_[i];
    float* w = store_->Value(ids_[i].w);
    const bool zero = zero_last && i + 1 == layers_.size();
    for (int64_t k = 0; k < int64_t(l.out) * l.in; ++k) {
      float v = 0.0f;
      if (!zero) {  // truncated normal at +-2 absolute (= +-100 sigma): plain N(0, 0.02)
        do { v = 0.02f * rng.NormalF(); } while (std::fabs(v) > 2.0f);
      }
      w[k] = v;
    }
    std::fill(store_->Value(ids_[i].b), store_->Value(ids_[i].b) + l.out, 0.0f);
    if (l.ln) {
      std::fill(store_->Value(ids_[i].g), store_->Value(ids_[i].g) + l.out, 1.0f);
      std::fill(store_->Value(ids_[i].beta), store_->Value(ids_[i].beta) + l.out, 0.0f);
    }
  }
}

int64_t Mlp::Macs() const {
  int64_t m = 0;
  for (const auto& l : layers_) m += int64_t(l.in) * l.out;
  return m;
}

const Mat& Mlp::Forward(MlpCache& c, bool use_mask) const {
  const size_t nl = layers_.size();
  IWM_CHECK(c.a.size() >= nl + 1, "Mlp: cache input not set");
  if (c.u.size() < nl) { c.u.resize(nl); c.xhat.resize(nl); c.rstd.resize(nl); }
  const int n = static_cast<int>(c.a[0].rows());
  IWM_CHECK(c.a[0].cols() == layers_[0].in, "Mlp: input has ", c.a[0].cols(),
            " columns (expected ", layers_[0].in, ")");
  for (size_t i = 0; i < nl; ++i) {
    const LayerSpec& l = layers_[i];
    const Ids& id = ids_[i];
    MatMap W(store_->Value(id.w), l.out, l.in);
    VecMap b(store_->Value(id.b), l.out);
    Mat& h = l.ln ? c.xhat[i] : c.a[i + 1];
    h.resize(n, l.out);
    h.noalias() = c.a[i] * W.transpose();
    h.rowwise() += b.transpose();
    if (i == 0 && use_mask) h.array() *= c.mask.array();
    if (!l.ln) continue;
    Mat& y = c.a[i + 1];
    y.resize(n, l.out);
    c.rstd[i].resize(n);
    const float* g = store_->Value(id.g);
    const float* be = store_->Value(id.beta);
    const bool keep_u = l.act == Act::kMish;
    if (keep_u) c.u[i].resize(n, l.out);
    for (int r = 0; r < n; ++r) {
      float* hr = h.row(r).data();
      double mean = 0.0;
      for (int j = 0; j < l.out; ++j) mean += hr[j];
      const float mu = static_cast<float>(mean / l.out);
      double var = 0.0;
      for (int j = 0; j < l.out; ++j) { const float d = hr[j] - mu; var += double(d) * d; }
      const float rs = 1.0f / std::sqrt(static_cast<float>(var / l.out) + 1e-5f);
      c.rstd[i](r) = rs;
      float* yr = y.row(r).data();
      float* ur = keep_u ? c.u[i].row(r).data() : nullptr;
      for (int j = 0; j < l.out; ++j) {
        const float xh = (hr[j] - mu) * rs;
        hr[j] = xh;
        const float u = xh * g[j] + be[j];
        if (ur) ur[j] = u;
        switch (l.act) {
          case Act::kMish: yr[j] = Mish(u); break;
          case Act::kReLU: yr[j] = u > 0.0f ? u : 0.0f; break;
          default: yr[j] = u;
        }
      }
      if (l.act == Act::kSimNorm) SimNormRows(yr, l.out, simnorm_dim_);
    }
  }
  return c.a[nl];
}

void Mlp::Backward(MlpCache& c, const Mat& dy, bool param_grads, Mat* dx, bool use_mask) {
  const int nl = static_cast<int>(layers_.size());
  const int n = static_cast<int>(c.a[0].rows());
  Mat* cur = &c.d0;
  Mat* nxt = &c.d1;
  *cur = dy;
  for (int i = nl - 1; i >= 0; --i) {
    const LayerSpec& l = layers_[i];
    const Ids& id = ids_[i];
    Mat& d = *cur;  // gradient w.r.t. the layer output, becomes dh in place
    if (l.ln) {
      const Mat& y = c.a[i + 1];
      const float* g = store_->Value(id.g);
      float* dg = store_->Grad(id.g);
      float* dbe = store_->Grad(id.beta);
      for (int r = 0; r < n; ++r) {
        float* dr = d.row(r).data();
        if (l.act == Act::kMish) {
          const float* ur = c.u[i].row(r).data();
          for (int j = 0; j < l.out; ++j) dr[j] *= MishGrad(ur[j]);
        } else if (l.act == Act::kReLU) {
          const float* yr = y.row(r).data();
          for (int j = 0; j < l.out; ++j) if (yr[j] <= 0.0f) dr[j] = 0.0f;
        } else if (l.act == Act::kSimNorm) {
          SimNormBackward(y.row(r).data(), dr, l.out, simnorm_dim_);
        }
        const float* xr = c.xhat[i].row(r).data();
        float m1 = 0.0f, m2 = 0.0f;
        for (int j = 0; j < l.out; ++j) {
          if (param_grads) { dg[j] += dr[j] * xr[j]; dbe[j] += dr[j]; }
          const float dxh = dr[j] * g[j];
          dr[j] = dxh;
          m1 += dxh;
          m2 += dxh * xr[j];
        }
        m1 /= l.out;
        m2 /= l.out;
        const float rs = c.rstd[i](r);
        for (int j = 0; j < l.out; ++j) dr[j] = rs * (dr[j] - m1 - xr[j] * m2);
      }
    }
    if (i == 0 && use_mask) d.array() *= c.mask.array();
    MatMap W(store_->Value(id.w), l.out, l.in);
    if (param_grads) {
      MatMap dW(store_->Grad(id.w), l.out, l.in);
      VecMap db(store_->Grad(id.b), l.out);
      dW.noalias() += d.transpose() * c.a[i];
      db += d.colwise().sum().transpose();
    }
    if (i > 0) {
      nxt->resize(n, l.in);
      nxt->noalias() = d * W;
      std::swap(cur, nxt);
    } else if (dx) {
      dx->resize(n, l.in);
      dx->noalias() = d * W;
    }
  }
}

}  // namespace iwm::agent
