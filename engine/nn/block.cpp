#include "nn/block.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/op_util.h"
#include "nn/parallel.h"

namespace iwm::nn {

// ---------------- ParamStore ----------------
int ParamStore::Add(const std::string& name, std::vector<int64_t> shape, int group,
                    int64_t view_rows) {
  IWM_CHECK(value_.empty(), "ParamStore: Add after Allocate (", name, ")");
  ParamInfo p;
  p.name = name;
  p.size = 1;
  for (int64_t d : shape) p.size *= static_cast<size_t>(d);
  p.shape = std::move(shape);
  p.offset = total_;
  p.group = group;
  p.view_rows = view_rows > 0 ? view_rows : (p.shape.size() >= 2 ? p.shape[0] : 1);
  total_ += (p.size + 15) / 16 * 16;
  params_.push_back(std::move(p));
  return static_cast<int>(params_.size()) - 1;
}

void ParamStore::Allocate() {
  value_.assign(total_, 0.0f);
  grad_.assign(total_, 0.0f);
  views_.clear();
  views_.reserve(params_.size());
  for (const ParamInfo& p : params_) {
    const int64_t cols = p.view_rows > 0 ? int64_t(p.size) / p.view_rows : 0;
    views_.emplace_back(p.name, p.shape, value_.data() + p.offset, grad_.data() + p.offset,
                        p.view_rows, cols);
  }
}

ParameterSet ParamStore::Parameters(const std::string& prefix) {
  ParameterSet s;
  for (size_t i = 0; i < views_.size(); ++i) s.Add(views_[i], prefix + params_[i].name);
  return s;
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

void DropoutMask(Rng& rng, float p, Mat* m) { DropoutMask(rng, p, m->data(), m->size()); }

// ---------------- Mlp ----------------
void MlpBlockCache::Reserve(size_t layers) {
  // a is sized once for the deepest MlpBlock, so references to a[0] survive Forward.
  if (a.size() < kMaxLayers + 1) a.resize(kMaxLayers + 1);
  if (u.size() >= layers) return;
  u.resize(layers);
  e.resize(layers);
  xhat.resize(layers);
  rstd.resize(layers);
}

Mat& MlpBlockCache::Input(int n, int in) {
  Reserve(0);
  a[0].resize(n, in);
  ext_in = nullptr;
  return a[0];
}

void MlpBlockCache::External(const float* x, int n) {
  Reserve(0);
  ext_in = x;
  ext_rows = n;
}

void MlpBlock::Create(ParamStore* store, const std::string& prefix, std::vector<LayerSpec> layers,
                      int simnorm_dim, int group, int members) {
  IWM_CHECK(members >= 1, "MlpBlock: members must be >= 1 (got ", members, ")");
  members_ = members;
  member_ = 0;
  store_ = store;
  layers_ = std::move(layers);
  IWM_CHECK(layers_.size() <= size_t(MlpBlockCache::kMaxLayers), "MlpBlock: ", layers_.size(),
            " layers (expected at most ", MlpBlockCache::kMaxLayers, ")");
  simnorm_dim_ = simnorm_dim;
  ids_.clear();
  for (size_t i = 0; i < layers_.size(); ++i) {
    const LayerSpec& l = layers_[i];
    const std::string p = prefix + std::to_string(i) + ".";
    Ids id;
    if (members == 1) {
      id.w = store->Add(p + "weight", {l.out, l.in}, group);
      if (l.bias) id.b = store->Add(p + "bias", {l.out}, group);
    } else {  // stacked as the official TD-MPC2 Ensemble: [K, out, in] as (K out) x in
      id.w = store->Add(p + "weight", {members, l.out, l.in}, group, int64_t(members) * l.out);
      if (l.bias) id.b = store->Add(p + "bias", {members, l.out}, group, 1);
    }
    if (l.ln) {
      const int64_t rows = members == 1 ? 0 : 1;
      std::vector<int64_t> shape =
          members == 1 ? std::vector<int64_t>{l.out} : std::vector<int64_t>{members, l.out};
      id.g = store->Add(p + "ln.weight", shape, group, rows);
      id.beta = store->Add(p + "ln.bias", shape, group, rows);
    }
    ids_.push_back(id);
  }
}

void MlpBlock::Init(Rng& rng, bool zero_last) {
  for (size_t i = 0; i < layers_.size(); ++i) {
    const LayerSpec& l = layers_[i];
    float* w = V(ids_[i].w, int64_t(l.out) * l.in);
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
    if (l.bias) std::fill(V(ids_[i].b, l.out), V(ids_[i].b, l.out) + l.out, 0.0f);
    if (l.ln) {
      std::fill(V(ids_[i].g, l.out), V(ids_[i].g, l.out) + l.out, 1.0f);
      std::fill(V(ids_[i].beta, l.out), V(ids_[i].beta, l.out) + l.out, 0.0f);
    }
  }
}

MlpBlock MlpBlock::Member(int k) const {
  IWM_CHECK(k >= 0 && k < members_, "MlpBlock: member ", k, " of ", members_);
  MlpBlock m = *this;
  m.member_ = k;
  return m;
}

float* MlpBlock::weight(size_t i) const {
  return V(ids_[i].w, int64_t(layers_[i].out) * layers_[i].in);
}

int64_t MlpBlock::Macs() const {
  int64_t m = 0;
  for (const auto& l : layers_) m += int64_t(l.in) * l.out;
  return m;
}

NormAct MlpBlock::NormSpec(size_t i, int64_t rows) const {
  NormAct k;
  k.rows = rows;
  k.cols = layers_[i].out;
  k.gamma = V(ids_[i].g, k.cols);
  k.beta = V(ids_[i].beta, k.cols);
  k.act = layers_[i].act;
  k.simnorm_group = simnorm_dim_;
  return k;
}

Mat& MlpBlock::Layer0Output(MlpBlockCache& c, int n) const {
  c.Reserve(layers_.size());
  Mat& h = layers_[0].ln ? c.xhat[0] : c.a[1];
  h.resize(n, layers_[0].out);
  return h;
}

const Mat& MlpBlock::Forward(MlpBlockCache& c, bool use_mask, bool layer0_done) const {
  const size_t nl = layers_.size();
  IWM_CHECK(c.a.size() >= nl + 1, "MlpBlock: cache input not set");
  c.Reserve(nl);
  const int n = layer0_done ? int((layers_[0].ln ? c.xhat[0] : c.a[1]).rows()) : c.rows();
  IWM_CHECK(layer0_done || c.ext_in || c.a[0].cols() == layers_[0].in, "MlpBlock: input has ",
            c.a[0].cols(), " columns (expected ", layers_[0].in, ")");
  for (size_t i = 0; i < nl; ++i) {
    const LayerSpec& l = layers_[i];
    const Ids& id = ids_[i];
    MatMap W(V(id.w, int64_t(l.out) * l.in), l.out, l.in);
    const float* b = l.bias ? V(id.b, l.out) : nullptr;
    float* y =
        i + 1 == nl && c.ext_out ? c.ext_out : (c.a[i + 1].resize(n, l.out), c.a[i + 1].data());
    MatMap h(l.ln ? (c.xhat[i].resize(n, l.out), c.xhat[i].data()) : y, n, l.out);
    const bool add_bias = !(i == 0 && layer0_done);
    const bool mask = i == 0 && use_mask;
    if (add_bias) MatMulABt(n, l.out, l.in, c.In(i), l.in, W.data(), l.in, 0.0f, h.data(), l.out);
    if (!l.ln) {
      if (add_bias && b) h.rowwise() += Eigen::Map<const Vec>(b, l.out).transpose();
      if (mask) h.array() *= c.Mask().array();
      continue;
    }
    c.rstd[i].resize(n);
    const bool mish = l.act == Act::kMish;
    if (mish) {
      c.u[i].resize(n, l.out);
      c.e[i].resize(n, l.out);
    }
    NormActForward(NormSpec(i, n), h.data(), h.data(), add_bias ? b : nullptr,
                   mask ? c.Mask().data() : nullptr, c.rstd[i].data(),
                   mish ? c.u[i].data() : nullptr, mish ? c.e[i].data() : nullptr, y);
  }
  return c.a[nl];
}

void MlpBlock::Backward(MlpBlockCache& c, const Eigen::Ref<const Mat>& dy, bool param_grads,
                        float* dx, int ldx, bool add, bool use_mask, int dx_col0) {
  const int nl = static_cast<int>(layers_.size());
  const int n = c.rows();
  // c.d[i]: the gradient w.r.t. layer i's output, one buffer a layer so that each keeps its
  // shape from call to call (Eigen reallocates on every change of size).
  // dy itself serves as the last layer's unless that layer rewrites it (LayerNorm, mask).
  if (c.d.size() < size_t(nl)) c.d.resize(nl);
  const bool copy_dy = layers_.back().ln || (nl == 1 && use_mask);
  if (copy_dy) c.d[nl - 1] = dy;
  for (int i = nl - 1; i >= 0; --i) {
    const LayerSpec& l = layers_[i];
    const Ids& id = ids_[i];
    Mat& d = c.d[i];  // becomes dh in place
    const bool own = i < nl - 1 || copy_dy;
    const float* dp = own ? d.data() : dy.data();
    const int ldd = own ? l.out : int(dy.outerStride());
    if (l.ln) {
      const bool mish = l.act == Act::kMish;
      const float* y = i + 1 == nl && c.ext_out ? c.ext_out : c.a[i + 1].data();
      NormActBackward(NormSpec(i, n), d.data(), y, mish ? c.u[i].data() : nullptr,
                      mish ? c.e[i].data() : nullptr, c.xhat[i].data(), c.rstd[i].data(),
                      param_grads ? G(id.g, l.out) : nullptr,
                      param_grads ? G(id.beta, l.out) : nullptr);
    }
    if (i == 0 && use_mask) d.array() *= c.Mask().array();
    MatMap W(V(id.w, int64_t(l.out) * l.in), l.out, l.in);
    if (param_grads) {
      MatMap dW(G(id.w, int64_t(l.out) * l.in), l.out, l.in);
      MatMulAtB(l.out, l.in, n, dp, ldd, c.In(i), l.in, 1.0f, dW.data(), l.in);
      using Strided = Eigen::Map<const Mat, 0, Eigen::OuterStride<>>;
      const Strided dm(dp, n, l.out, Eigen::OuterStride<>(ldd));
      if (l.bias) VecMap(G(id.b, l.out), l.out) += dm.colwise().sum().transpose();
    }
    if (i > 0) {
      c.d[i - 1].resize(n, l.in);
      MatMulAB(n, l.in, l.out, dp, ldd, W.data(), l.in, 0.0f, c.d[i - 1].data(), l.in);
    } else if (dx) {
      IWM_CHECK(dx_col0 >= 0 && dx_col0 < l.in, "MlpBlock: dx_col0 ", dx_col0, " (expected 0..",
                l.in - 1, ")");
      MatMulAB(n, l.in - dx_col0, l.out, dp, ldd, W.data() + dx_col0, l.in, add ? 1.0f : 0.0f, dx,
               ldx);
    }
  }
}

// ---------------- MlpBlockOp ----------------
namespace {
struct MlpOpState : OpState {
  MlpBlock* block = nullptr;
  MlpBlockCache cache;
  bool mask = false, param_grads = false;
};

// The layer shapes of a block as a state key: blocks of one shape (an ensemble's members,
// the policy step's two Q heads drawn from K) share the node's buffers.
uint64_t ShapeKey(const MlpBlock& block) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a over (in, out, ln, act) per layer
  for (const LayerSpec& l : block.layers())
    for (int64_t v : {int64_t(l.in), int64_t(l.out), int64_t(l.ln), int64_t(l.act)})
      h = (h ^ uint64_t(v)) * 1099511628211ull;
  return h;
}

// The input gradient goes straight into the input's gradient buffer. Only its columns that
// reach something are formed; the op adds nothing to the dead ones (zeroed when it writes the
// buffer first).
void MlpBlockBackward(Tape& t, Node& n) {
  auto& st = *static_cast<MlpOpState*>(n.state);
  Tensor* g = nullptr;
  bool first = false;
  int64_t c0 = 0;
  if (detail::Needs(t, n, 0)) {
    c0 = detail::LeadingConstantColumns(t, t.node(n.inputs[0]));
    g = &t.GradTarget(n.inputs[0], &first);
    if (first) g->map().leftCols(c0).setZero();
  }
  st.block->Backward(st.cache, n.grad.map(), st.param_grads, g ? g->data() + c0 : nullptr,
                     g ? int(g->cols()) : 0, !first, st.mask, int(c0));
}
}  // namespace

Var MlpBlockOp(MlpBlock& block, Var x, bool param_grads, const Mat* mask, Rng* rng, float p) {
  IWM_CHECK(x.valid(), "nn.mlp: input is an empty Var");
  const Tensor& xv = x.value();
  IWM_CHECK(xv.cols() == block.in_dim(), "nn.mlp: input has ", xv.cols(), " features (expected ",
            block.in_dim(), ")");
  Tape& t = *x.tape;
  Node& node = t.NewNode("mlp", MlpBlockBackward, {x});
  node.requires_grad = t.grad_enabled() && (node.requires_grad || param_grads);
  MlpOpState* st = &t.StateOf<MlpOpState>(node, ShapeKey(block), xv.rows());
  st->block = &block;
  st->param_grads = param_grads && node.requires_grad;
  const int rows = static_cast<int>(xv.rows());
  st->cache.External(xv.data(), rows);
  st->mask = mask != nullptr || (rng != nullptr && p > 0.0f);
  if (mask != nullptr) {
    IWM_CHECK(mask->rows() == rows && mask->cols() == block.first_out(), "nn.mlp: mask is ",
              mask->rows(), " x ", mask->cols(), " (expected ", rows, " x ", block.first_out(),
              ")");
  }
  st->cache.ext_mask = mask;
  if (mask == nullptr && st->mask) {
    st->cache.mask.resize(rows, block.first_out());
    DropoutMask(*rng, p, &st->cache.mask);
  }
  node.value.Resize(rows, block.out_dim());
  st->cache.ext_out = node.value.data();  // written and read in place: no copy
  block.Forward(st->cache, st->mask);
  return t.VarOf(node);
}

}  // namespace iwm::nn
