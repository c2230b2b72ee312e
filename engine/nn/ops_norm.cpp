// Row ops: layer norm, (grouped) softmax, log-softmax and SimNorm, soft-target cross-entropy,
// MSE and dropout. Row ops work one row at a time so each row is read from memory once.
#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/op_util.h"
#include "nn/ops.h"

namespace iwm::nn {
namespace {
using detail::Accum;
using detail::In;
using detail::Needs;
using Seg = Eigen::Map<Eigen::ArrayXf>;
using CSeg = Eigen::Map<const Eigen::ArrayXf>;

Tape& TapeOf(Var x, const char* name) {
  IWM_CHECK(x.valid(), "nn.", name, ": input is an empty Var (expected the result of an op)");
  x.tape->CheckVar(x, name);
  return *x.tape;
}

int64_t GroupOf(const Tensor& x, int64_t group, const char* name) {
  if (group == 0) group = x.cols();
  IWM_CHECK(group > 0 && x.cols() % group == 0, "nn.", name, ": ", x.cols(),
            " columns do not split into groups of ", group, " (expected a divisor)");
  return group;
}

// Splits rows over the pool when an op touches at least this many elements (a pool wake-up
// costs tens of microseconds on a loaded machine; 256 x 512 measured no faster on 2 threads).
constexpr int64_t kParallelElems = 256 * 1024;

// Runs f(r0, r1, slot) over row blocks: serially (one slot) for small tensors, else one
// block per pool worker (slot = block index, stable for a thread count). Returns the number
// of slots used, so callers can reduce per-slot partial sums in a fixed order.
template <class F>
int RowBlocks(int64_t rows, int64_t elems, F& f) {
  const int threads = detail::PoolThreads();
  if (threads == 1 || elems < kParallelElems || rows < 2 * threads) {
    f(int64_t{0}, rows, 0);
    return 1;
  }
  auto task = [&](size_t i, int) {
    f(rows * static_cast<int64_t>(i) / threads, rows * static_cast<int64_t>(i + 1) / threads,
      static_cast<int>(i));
  };
  detail::ParallelTasks(static_cast<size_t>(threads), task);
  return threads;
}

// ---- layer norm: aux[0] = mean, aux[1] = rstd, both [rows, groups] ----
void LayerNormBackward(Tape& t, Node& n) {
  const Tensor& x = In(t, n, 0);
  const Tensor& dy = n.grad;
  const int64_t g = n.i[0], cols = x.cols(), ng = cols / g;
  const bool affine = n.inputs[1] >= 0;
  const float* gamma = affine ? In(t, n, 1).data() : nullptr;
  const bool need_x = Needs(t, n, 0);
  const bool need_g = affine && Needs(t, n, 1);
  const bool need_b = affine && Needs(t, n, 2);
  bool first_x = false, fg = false, fb = false;
  Tensor* dx = need_x ? &t.GradTarget(n.inputs[0], &first_x) : nullptr;
  Tensor* dgamma = need_g ? &t.GradTarget(n.inputs[1], &fg) : nullptr;
  Tensor* dbeta = need_b ? &t.GradTarget(n.inputs[2], &fb) : nullptr;
  if (dgamma && fg) dgamma->SetZero();
  if (dbeta && fb) dbeta->SetZero();
  // Two sweeps per group, both in L1: (1) the reductions m1 = sum(gy), m2 = sum(gy * xhat)
  // with gy = dy * gamma, fused with the dgamma/dbeta accumulation; (2) dx.
  Tensor& ones = n.aux[2];
  if (!gamma) {
    ones.Resize(1, cols);
    ones.Fill(1.0f);
  }
  const float* gam = gamma ? gamma : ones.data();
  const float inv_g = 1.0f / static_cast<float>(g);
  // With several row blocks, dgamma/dbeta accumulate into per-block partials (scratch rows)
  // that are summed in block order afterwards: deterministic for a thread count.
  const int threads = detail::PoolThreads();
  const bool split = threads > 1 && x.size() >= kParallelElems && x.rows() >= 2 * threads;
  if (split && (dgamma || dbeta)) {
    if (static_cast<int>(n.scratch.size()) < threads) n.scratch.resize(threads);
    for (int i = 0; i < threads; ++i) {
      n.scratch[i].Resize(2, cols);
      n.scratch[i].SetZero();
    }
  }
  auto rows_fn = [&](int64_t r0, int64_t r1, int slot) {
    float* dg_base = dgamma ? (split ? n.scratch[slot].row(0) : dgamma->data()) : nullptr;
    float* db_base = dbeta ? (split ? n.scratch[slot].row(1) : dbeta->data()) : nullptr;
    for (int64_t r = r0; r < r1; ++r) {
      for (int64_t k = 0; k < ng; ++k) {
        const float mean = n.aux[0](r, k), rstd = n.aux[1](r, k);
        const float* xr = x.row(r) + k * g;
        const float* dr = dy.row(r) + k * g;
        const float* gm = gam + k * g;
        float m1 = 0.0f, m2 = 0.0f;
        if (dgamma && dbeta) {
          float* dgr = dg_base + k * g;
          float* dbr = db_base + k * g;
#pragma omp simd reduction(+ : m1, m2)
          for (int64_t j = 0; j < g; ++j) {
            const float xh = (xr[j] - mean) * rstd;
            const float gy = dr[j] * gm[j];
            dgr[j] += dr[j] * xh;
            dbr[j] += dr[j];
            m1 += gy;
            m2 += gy * xh;
          }
        } else {
          if (dgamma) Seg(dg_base + k * g, g) += CSeg(dr, g) * (CSeg(xr, g) - mean) * rstd;
          if (dbeta) Seg(db_base + k * g, g) += CSeg(dr, g);
          if (!dx) continue;
#pragma omp simd reduction(+ : m1, m2)
          for (int64_t j = 0; j < g; ++j) {
            const float xh = (xr[j] - mean) * rstd;
            const float gy = dr[j] * gm[j];
            m1 += gy;
            m2 += gy * xh;
          }
        }
        if (!dx) continue;
        m1 *= inv_g;
        m2 *= inv_g;
        float* dxr = dx->row(r) + k * g;
        if (first_x) {
#pragma omp simd
          for (int64_t j = 0; j < g; ++j) {
            dxr[j] = rstd * (dr[j] * gm[j] - m1 - (xr[j] - mean) * rstd * m2);
          }
        } else {
#pragma omp simd
          for (int64_t j = 0; j < g; ++j) {
            dxr[j] += rstd * (dr[j] * gm[j] - m1 - (xr[j] - mean) * rstd * m2);
          }
        }
      }
    }
  };
  const int slots = RowBlocks(x.rows(), x.size(), rows_fn);
  if (split && slots > 1) {
    for (int i = 0; i < slots; ++i) {
      if (dgamma) dgamma->map() += n.scratch[i].map().row(0);
      if (dbeta) dbeta->map() += n.scratch[i].map().row(1);
    }
  }
}

// ---- softmax family: aux[0] = softmax probabilities (log-softmax keeps them too) ----
// Writes softmax of each group of row x into p; returns nothing. Row-wide exp is one
// vectorised pass.
// A row of `cols` values seen as a g x (cols/g) column-major matrix: column k is group k,
// so per-group reductions are vectorised column reductions (SimNorm: 64 columns of 8).
using GroupView = Eigen::Map<Eigen::MatrixXf>;
using CGroupView = Eigen::Map<const Eigen::MatrixXf>;

// Groups of a compile-time width G (SimNorm's 8): each group is one SIMD packet, so max,
// exp, sum and scale are single packet operations.
template <int G>
void SoftmaxRowFixed(const float* x, float* p, int64_t ng, float* lse_out) {
  using V = Eigen::Matrix<float, G, 1>;
  for (int64_t k = 0; k < ng; ++k) {
    Eigen::Map<const V> xs(x + k * G);
    Eigen::Map<V> ps(p + k * G);
    const float m = xs.maxCoeff();
    ps = (xs.array() - m).exp().matrix();
    const float sum = ps.sum();
    ps *= 1.0f / sum;
    if (lse_out) lse_out[k] = m + std::log(sum);
  }
}

template <int G>
void SoftmaxBackRowFixed(const float* y, const float* dy, float* dx, int64_t ng, bool first) {
  using V = Eigen::Matrix<float, G, 1>;
  for (int64_t k = 0; k < ng; ++k) {
    Eigen::Map<const V> ys(y + k * G), ds(dy + k * G);
    Eigen::Map<V> xs(dx + k * G);
    const float s = ys.dot(ds);
    if (first) {
      xs.array() = ys.array() * (ds.array() - s);
    } else {
      xs.array() += ys.array() * (ds.array() - s);
    }
  }
}

// Softmax of each group of row x into p; if lse_out, also log-sum-exp per group.
void SoftmaxRow(const float* x, float* p, int64_t cols, int64_t g, float* lse_out) {
  const int64_t ng = cols / g;
  if (g == 8) return SoftmaxRowFixed<8>(x, p, ng, lse_out);
  if (g == 16) return SoftmaxRowFixed<16>(x, p, ng, lse_out);
  CGroupView xs(x, g, ng);
  GroupView ps(p, g, ng);
  float mx_buf[64];
  Eigen::Map<Eigen::RowVectorXf> mx(mx_buf, ng <= 64 ? ng : 0);
  if (ng <= 64) {
    mx = xs.colwise().maxCoeff();
    ps = (xs.rowwise() - mx).array().exp().matrix();
    for (int64_t k = 0; k < ng; ++k) {
      const float sum = ps.col(k).sum();
      ps.col(k) *= 1.0f / sum;
      if (lse_out) lse_out[k] = mx_buf[k] + std::log(sum);
    }
    return;
  }
  for (int64_t k = 0; k < ng; ++k) {  // many groups: one at a time, no scratch needed
    const float m = xs.col(k).maxCoeff();
    ps.col(k) = (xs.col(k).array() - m).exp().matrix();
    const float sum = ps.col(k).sum();
    ps.col(k) *= 1.0f / sum;
    if (lse_out) lse_out[k] = m + std::log(sum);
  }
}

void SoftmaxBackward(Tape& t, Node& n) {
  const Tensor& y = n.value;
  const Tensor& dy = n.grad;
  const int64_t g = n.i[0], cols = y.cols(), ng = cols / g;
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  if (g == 8 || g == 16) {
    auto rows_fn = [&](int64_t r0, int64_t r1, int) {
      for (int64_t r = r0; r < r1; ++r) {
        if (g == 8) SoftmaxBackRowFixed<8>(y.row(r), dy.row(r), dx.row(r), ng, first);
        if (g == 16) SoftmaxBackRowFixed<16>(y.row(r), dy.row(r), dx.row(r), ng, first);
      }
    };
    RowBlocks(y.rows(), y.size(), rows_fn);
    return;
  }
  for (int64_t r = 0; r < y.rows(); ++r) {
    CGroupView ys(y.row(r), g, ng), ds(dy.row(r), g, ng);
    GroupView xs(dx.row(r), g, ng);
    for (int64_t k = 0; k < ng; ++k) {
      const float s = ys.col(k).dot(ds.col(k));
      if (first) {
        xs.col(k).array() = ys.col(k).array() * (ds.col(k).array() - s);
      } else {
        xs.col(k).array() += ys.col(k).array() * (ds.col(k).array() - s);
      }
    }
  }
}

void LogSoftmaxBackward(Tape& t, Node& n) {
  const Tensor& p = n.aux[0];
  const Tensor& dy = n.grad;
  const int64_t g = n.i[0], cols = p.cols(), ng = cols / g;
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  for (int64_t r = 0; r < p.rows(); ++r) {
    for (int64_t k = 0; k < ng; ++k) {
      CSeg ps(p.row(r) + k * g, g), dys(dy.row(r) + k * g, g);
      const float s = dys.sum();
      Seg dxs(dx.row(r) + k * g, g);
      if (first) {
        dxs = dys - ps * s;
      } else {
        dxs += dys - ps * s;
      }
    }
  }
}

Var SoftmaxImpl(const char* name, Var x, int64_t group, bool log) {
  Tape& t = TapeOf(x, name);
  const Tensor& xv = x.value();
  const int64_t g = GroupOf(xv, group, name);
  Node& n = t.NewNode(name, log ? LogSoftmaxBackward : SoftmaxBackward, {x});
  n.i[0] = g;
  n.value.Resize(xv.rows(), xv.cols());
  detail::KeepImageShape(xv, n.value);
  if (!log) {
    auto rows_fn = [&](int64_t r0, int64_t r1, int) {
      for (int64_t r = r0; r < r1; ++r)
        SoftmaxRow(xv.row(r), n.value.row(r), xv.cols(), g, nullptr);
    };
    RowBlocks(xv.rows(), xv.size(), rows_fn);
  } else {
    n.aux[0].Resize(xv.rows(), xv.cols());
    n.aux[1].Resize(1, xv.cols() / g);
    float* lse = n.aux[1].data();
    for (int64_t r = 0; r < xv.rows(); ++r) {
      SoftmaxRow(xv.row(r), n.aux[0].row(r), xv.cols(), g, lse);
      for (int64_t k = 0; k < xv.cols() / g; ++k) {
        Seg(n.value.row(r) + k * g, g) = CSeg(xv.row(r) + k * g, g) - lse[k];
      }
    }
  }
  return t.VarOf(n);
}

// ---- soft cross-entropy: aux[0] = softmax, aux[1] = target row sums [rows, 1] ----
void SoftCeBackward(Tape& t, Node& n) {
  if (!Needs(t, n, 0)) return;
  const Tensor& p = n.aux[0];
  const Tensor& target = In(t, n, 1);
  const Tensor& dy = n.grad;
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  for (int64_t r = 0; r < p.rows(); ++r) {
    const float s = n.aux[1](r, 0), d = dy(r, 0);
    CSeg ps(p.row(r), p.cols()), ts(target.row(r), p.cols());
    Seg dxs(dx.row(r), p.cols());
    if (first) {
      dxs = d * (s * ps - ts);
    } else {
      dxs += d * (s * ps - ts);
    }
  }
}

void MseBackward(Tape& t, Node& n) {
  const Tensor& a = In(t, n, 0);
  const Tensor& b = In(t, n, 1);
  const float s = 2.0f * n.grad(0, 0) / static_cast<float>(a.size());
  CSeg av(a.data(), a.size()), bv(b.data(), b.size());
  for (int k = 0; k < 2; ++k) {
    if (!Needs(t, n, k)) continue;
    bool first;
    Tensor& g = t.GradTarget(n.inputs[k], &first);
    Seg gs(g.data(), g.size());
    const float sk = k == 0 ? s : -s;
    if (first) {
      gs = sk * (av - bv);
    } else {
      gs += sk * (av - bv);
    }
  }
}

void DropoutBackward(Tape& t, Node& n) {
  const Tensor& mask = n.aux[0];
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  Seg dxs(dx.data(), dx.size());
  CSeg ms(mask.data(), mask.size()), dys(n.grad.data(), n.grad.size());
  if (first) {
    dxs = dys * ms;
  } else {
    dxs += dys * ms;
  }
}

}  // namespace

Var LayerNormOp(Var x, Var gamma, Var beta, int64_t group, float eps) {
  Tape& t = TapeOf(x, "layer_norm");
  const Tensor& xv = x.value();
  const int64_t g = GroupOf(xv, group, "layer_norm");
  IWM_CHECK(gamma.valid() == beta.valid(), "nn.layer_norm: give both gamma and beta, or neither");
  const float* gp = nullptr;
  const float* bp = nullptr;
  if (gamma.valid()) {
    t.CheckVar(gamma, "layer_norm");
    t.CheckVar(beta, "layer_norm");
    for (const Tensor* p : {&gamma.value(), &beta.value()}) {
      IWM_CHECK(p->rows() == 1 && p->cols() == xv.cols(), "nn.layer_norm: affine shape ",
                p->ShapeString(), " (expected [1, ", xv.cols(), "])");
    }
    gp = gamma.value().data();
    bp = beta.value().data();
  }
  Node& n = t.NewNode("layer_norm", LayerNormBackward, {x, gamma, beta});
  n.i[0] = g;
  const int64_t ng = xv.cols() / g;
  n.value.Resize(xv.rows(), xv.cols());
  n.aux[0].Resize(xv.rows(), ng);
  n.aux[1].Resize(xv.rows(), ng);
  auto rows_fn = [&](int64_t r0, int64_t r1, int) {
    for (int64_t r = r0; r < r1; ++r) {
      for (int64_t k = 0; k < ng; ++k) {
        CSeg xs(xv.row(r) + k * g, g);
        const float mean = xs.mean();
        const float var = (xs - mean).square().mean();
        const float rstd = 1.0f / std::sqrt(var + eps);
        n.aux[0](r, k) = mean;
        n.aux[1](r, k) = rstd;
        Seg ys(n.value.row(r) + k * g, g);
        if (gp) {
          ys = (xs - mean) * rstd * CSeg(gp + k * g, g) + CSeg(bp + k * g, g);
        } else {
          ys = (xs - mean) * rstd;
        }
      }
    }
  };
  RowBlocks(xv.rows(), xv.size(), rows_fn);
  return t.VarOf(n);
}

Var SimNorm(Var x, int64_t group) { return SoftmaxImpl("simnorm", x, group, false); }
Var Softmax(Var x, int64_t group) { return SoftmaxImpl("softmax", x, group, false); }
Var LogSoftmax(Var x, int64_t group) { return SoftmaxImpl("log_softmax", x, group, true); }

Var SoftCrossEntropy(Var logits, Var target) {
  Tape& t = TapeOf(logits, "soft_cross_entropy");
  TapeOf(target, "soft_cross_entropy");
  IWM_CHECK(target.tape == &t, "nn.soft_cross_entropy: inputs belong to another tape");
  const Tensor& xv = logits.value();
  const Tensor& tv = target.value();
  IWM_CHECK(xv.SameShape(tv), "nn.soft_cross_entropy: target shape ", tv.ShapeString(),
            " differs from logits (expected ", xv.ShapeString(), ")");
  Node& n = t.NewNode("soft_cross_entropy", SoftCeBackward, {logits, target});
  n.value.Resize(xv.rows(), 1);
  n.aux[0].Resize(xv.rows(), xv.cols());
  n.aux[1].Resize(xv.rows(), 1);
  for (int64_t r = 0; r < xv.rows(); ++r) {
    float lse;
    SoftmaxRow(xv.row(r), n.aux[0].row(r), xv.cols(), xv.cols(), &lse);
    CSeg xs(xv.row(r), xv.cols()), ts(tv.row(r), xv.cols());
    const float s = ts.sum();
    n.aux[1](r, 0) = s;
    n.value(r, 0) = s * lse - (ts * xs).sum();
  }
  return t.VarOf(n);
}

Var Mse(Var a, Var b) {
  Tape& t = TapeOf(a, "mse");
  TapeOf(b, "mse");
  IWM_CHECK(b.tape == &t, "nn.mse: inputs belong to another tape");
  const Tensor& av = a.value();
  const Tensor& bv = b.value();
  IWM_CHECK(av.SameShape(bv), "nn.mse: shapes ", av.ShapeString(), " and ", bv.ShapeString(),
            " differ (expected equal)");
  IWM_CHECK(av.size() > 0, "nn.mse: empty inputs");
  Node& n = t.NewNode("mse", MseBackward, {a, b});
  n.value.Resize(1, 1);
  n.value(0, 0) = (CSeg(av.data(), av.size()) - CSeg(bv.data(), bv.size())).square().sum() /
                  static_cast<float>(av.size());
  return t.VarOf(n);
}

Var Dropout(Var x, float p, Rng& rng) {
  Tape& t = TapeOf(x, "dropout");
  IWM_CHECK(p >= 0.0f && p < 1.0f, "nn.dropout: probability ", p,
            " out of range (expected [0, 1))");
  if (p == 0.0f) return x;
  const Tensor& xv = x.value();
  Node& n = t.NewNode("dropout", DropoutBackward, {x});
  n.value.Resize(xv.rows(), xv.cols());
  detail::KeepImageShape(xv, n.value);
  n.aux[0].Resize(xv.rows(), xv.cols());
  const float keep = 1.0f / (1.0f - p);
  float* m = n.aux[0].data();
  for (int64_t i = 0, k = xv.size(); i < k; ++i) m[i] = rng.UniformF() < p ? 0.0f : keep;
  Seg(n.value.data(), xv.size()) = CSeg(xv.data(), xv.size()) * CSeg(m, xv.size());
  return t.VarOf(n);
}

}  // namespace iwm::nn
