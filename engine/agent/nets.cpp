#include "agent/nets.h"

#include <algorithm>
#include <cmath>

#include "agent/parallel.h"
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
  total_ += (p.size + 15) / 16 * 16;
  params_.push_back(std::move(p));
  return static_cast<int>(params_.size()) - 1;
}

void ParamStore::Allocate() {
  value_.assign(total_, 0.0f);
  grad_.assign(total_, 0.0f);
}

void ParamStore::ZeroGrad() {
  float* g = grad_.data();
  ParallelParts(int64_t(grad_.size()), 65536,
                [&](int, int64_t i0, int64_t i1) { std::fill(g + i0, g + i1, 0.0f); });
}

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

// Mish with one exponential: tanh(softplus(x)) = n / (n + 2), n = e^x (e^x + 2). The
// exponent is clamped at 20, where n / (n + 2) is 1 in float32 (so mish(x) = x, mish' = 1).
void MishRows(const Mat& u, Mat* e, Mat* y) {
  e->resize(u.rows(), u.cols());
  y->resize(u.rows(), u.cols());
  e->array() = u.array().min(20.0f).exp();
  y->array() = e->array() * (e->array() + 2.0f);
  y->array() = u.array() * y->array() / (y->array() + 2.0f);
}

void MishGradMul(const Mat& u, const Mat& e, Mat* d) {
  const int64_t n = u.size();
  const float* up = u.data();
  const float* ep = e.data();
  float* dp = d->data();
  // Elementwise: any split over threads gives the same bits.
  ParallelParts(n, 16384, [&](int, int64_t i0, int64_t i1) {
#pragma omp simd
    for (int64_t i = i0; i < i1; ++i) {
      const float ex = ep[i];
      const float nn = ex * (ex + 2.0f);
      const float t = nn / (nn + 2.0f);
      const float sig = ex / (1.0f + ex);
      dp[i] *= t + up[i] * (1.0f - t * t) * sig;
    }
  });
}

void SimNormRows(float* x, int64_t n, int g) {
  if (g == 8) {
    for (int64_t s = 0; s < n; s += 8) {
      Eigen::Map<Eigen::Array<float, 8, 1>> v(x + s);
      v = (v - v.maxCoeff()).exp();
      v /= v.sum();
    }
    return;
  }
  for (int64_t s = 0; s < n; s += g) {
    float* v = x + s;
    float m = v[0];
    for (int j = 1; j < g; ++j) m = std::max(m, v[j]);
    float z = 0.0f;
    for (int j = 0; j < g; ++j) {
      v[j] = std::exp(v[j] - m);
      z += v[j];
    }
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

// Bernoulli(p) drops drawn as the gaps between them: the number of kept entries before the
// next drop is geometric, G = floor(log(U) / log(1 - p)) with U uniform in (0, 1], since
// P(G >= g) = P(U <= (1 - p)^g) = (1 - p)^g. The same distribution as one uniform per entry,
// with about p n draws instead of n (3M masks entries per 5M update: 2.8% of its time).
void DropoutMask(Rng& rng, float p, Mat* m) {
  const float keep = 1.0f / (1.0f - p);
  float* d = m->data();
  const int64_t n = m->size();
  std::fill(d, d + n, keep);
  if (p <= 0.0f) return;
  if (p >= 1.0f) {
    std::fill(d, d + n, 0.0f);
    return;
  }
  const double inv_log_keep = 1.0 / std::log1p(-double(p));
  for (int64_t i = 0;; ++i) {
    const double gap = std::floor(std::log(1.0 - rng.Uniform()) * inv_log_keep);
    if (gap >= double(n - i)) break;
    i += int64_t(gap);
    d[i] = 0.0f;
  }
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
        do {
          v = 0.02f * rng.NormalF();
        } while (std::fabs(v) > 2.0f);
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

Mat& Mlp::Layer0Output(MlpCache& c, int n) const {
  const size_t nl = layers_.size();
  if (c.a.size() < MlpCache::kMaxLayers + 1) c.a.resize(MlpCache::kMaxLayers + 1);
  if (c.u.size() < nl) {
    c.u.resize(nl);
    c.e.resize(nl);
    c.xhat.resize(nl);
    c.rstd.resize(nl);
  }
  Mat& h = layers_[0].ln ? c.xhat[0] : c.a[1];
  h.resize(n, layers_[0].out);
  return h;
}

const Mat& Mlp::Forward(MlpCache& c, bool use_mask, bool layer0_done) const {
  const size_t nl = layers_.size();
  IWM_CHECK(c.a.size() >= nl + 1, "Mlp: cache input not set");
  if (c.u.size() < nl) {
    c.u.resize(nl);
    c.e.resize(nl);
    c.xhat.resize(nl);
    c.rstd.resize(nl);
  }
  const int n =
      static_cast<int>(layer0_done ? (layers_[0].ln ? c.xhat[0] : c.a[1]).rows() : c.a[0].rows());
  IWM_CHECK(layer0_done || c.a[0].cols() == layers_[0].in, "Mlp: input has ", c.a[0].cols(),
            " columns (expected ", layers_[0].in, ")");
  for (size_t i = 0; i < nl; ++i) {
    const LayerSpec& l = layers_[i];
    const Ids& id = ids_[i];
    MatMap W(store_->Value(id.w), l.out, l.in);
    VecMap b(store_->Value(id.b), l.out);
    Mat& h = l.ln ? c.xhat[i] : c.a[i + 1];
    const bool add_bias = !(i == 0 && layer0_done);
    const bool mask = i == 0 && use_mask;
    if (add_bias) {
      h.resize(n, l.out);
      MatMulABt(n, l.out, l.in, c.a[i].data(), l.in, W.data(), l.in, 0.0f, h.data(), l.out);
    }
    if (!l.ln) {
      if (add_bias) h.rowwise() += b.transpose();
      if (mask) h.array() *= c.mask.array();
      continue;
    }
    Mat& y = c.a[i + 1];
    y.resize(n, l.out);
    c.rstd[i].resize(n);
    Eigen::Map<const Eigen::RowVectorXf> g(store_->Value(id.g), l.out);
    Eigen::Map<const Eigen::RowVectorXf> be(store_->Value(id.beta), l.out);
    const float inv_out = 1.0f / float(l.out);
    const bool mish = l.act == Act::kMish;
    if (mish) {
      c.u[i].resize(n, l.out);
      c.e[i].resize(n, l.out);
    }
    // LayerNorm, affine and activation row by row (rows are independent, so splitting them
    // over threads does not change any result).
    ParallelParts(n, 32, [&](int, int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        auto hr = h.row(r).array();
        // Bias and dropout mask in the same pass (the same float operations as separate
        // passes over the whole matrix).
        if (add_bias) hr += b.transpose().array();
        if (mask) hr *= c.mask.row(r).array();
        const float mu = hr.sum() * inv_out;
        hr -= mu;
        const float rs = 1.0f / std::sqrt(hr.square().sum() * inv_out + 1e-5f);
        c.rstd[i](r) = rs;
        hr *= rs;
        auto yr = y.row(r).array();
        if (mish) {
          auto ur = c.u[i].row(r).array();
          auto er = c.e[i].row(r).array();
          ur = hr * g.array() + be.array();
          er = ur.min(20.0f).exp();
          yr = er * (er + 2.0f);
          yr = ur * yr / (yr + 2.0f);
        } else {
          yr = hr * g.array() + be.array();
          if (l.act == Act::kReLU) yr = yr.max(0.0f);
          if (l.act == Act::kSimNorm) SimNormRows(y.row(r).data(), l.out, simnorm_dim_);
        }
      }
    });
  }
  return c.a[nl];
}

void Mlp::Backward(MlpCache& c, const Mat& dy, bool param_grads, Mat* dx, bool use_mask,
                   int dx_col0) {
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
      (void)dg;
      float* dbe = store_->Grad(id.beta);
      if (l.act == Act::kMish) {
        MishGradMul(c.u[i], c.e[i], &d);
      } else if (l.act == Act::kReLU) {
        d.array() *= (y.array() > 0.0f).cast<float>();
      } else if (l.act == Act::kSimNorm) {
        SimNormBackward(y.data(), d.data(), d.size(), simnorm_dim_);
      }
      const Mat& xh = c.xhat[i];
      if (param_grads) {
        Eigen::Map<Eigen::RowVectorXf>(dg, l.out) +=
            (d.array() * xh.array()).colwise().sum().matrix();
        Eigen::Map<Eigen::RowVectorXf>(dbe, l.out) += d.colwise().sum();
      }
      const float inv_out = 1.0f / float(l.out);
      const auto ga = Eigen::Map<const Eigen::RowVectorXf>(g, l.out).array();
      ParallelParts(n, 32, [&](int, int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) {
          auto dr = d.row(r).array();
          dr *= ga;
          auto xr = xh.row(r).array();
          const float m1 = dr.sum() * inv_out;
          const float m2 = (dr * xr).sum() * inv_out;
          dr = c.rstd[i](r) * (dr - m1 - xr * m2);
        }
      });
    }
    if (i == 0 && use_mask) d.array() *= c.mask.array();
    MatMap W(store_->Value(id.w), l.out, l.in);
    if (param_grads) {
      MatMap dW(store_->Grad(id.w), l.out, l.in);
      VecMap db(store_->Grad(id.b), l.out);
      MatMulAtB(l.out, l.in, n, d.data(), l.out, c.a[i].data(), l.in, 1.0f, dW.data(), l.in);
      db += d.colwise().sum().transpose();
    }
    if (i > 0) {
      nxt->resize(n, l.in);
      MatMulAB(n, l.in, l.out, d.data(), l.out, W.data(), l.in, 0.0f, nxt->data(), l.in);
      std::swap(cur, nxt);
    } else if (dx) {
      IWM_CHECK(dx_col0 >= 0 && dx_col0 < l.in, "Mlp: dx_col0 ", dx_col0, " (expected 0..",
                l.in - 1, ")");
      const int cols = l.in - dx_col0;
      dx->resize(n, cols);
      MatMulAB(n, cols, l.out, d.data(), l.out, W.data() + dx_col0, l.in, 0.0f, dx->data(), cols);
    }
  }
}

}  // namespace iwm::agent
