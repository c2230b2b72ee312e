#include "sim/demos.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

#include "core/error.h"
#include "core/safetensors.h"

namespace iwm::sim {
namespace {
constexpr int64_t kMaxDemos = 1 << 20, kMaxDemoLength = 1 << 20;  // keeps n x T x 3 in size_t
}  // namespace

double SoftDtw(const double* a, int n, const double* b, int m, double gamma,
               std::vector<double>* scratch) {
  const double inf = std::numeric_limits<double>::infinity();
  const int w = m + 1;
  scratch->assign(static_cast<size_t>((n + 1) * w), inf);
  double* R = scratch->data();
  R[0] = 0;
  for (int i = 1; i <= n; ++i) {
    for (int j = 1; j <= m; ++j) {
      const double* x = a + 3 * (i - 1);
      const double* y = b + 3 * (j - 1);
      const double dx = x[0] - y[0], dy = x[1] - y[1], dz = x[2] - y[2];
      const double cost = dx * dx + dy * dy + dz * dz;
      const double r0 = R[(i - 1) * w + (j - 1)], r1 = R[(i - 1) * w + j], r2 = R[i * w + j - 1];
      // softmin_gamma = -gamma log sum exp(-r / gamma), computed stably.
      const double rmin = std::min({r0, r1, r2});
      double s = 0;
      for (double r : {r0, r1, r2})
        if (r < inf) s += std::exp(-(r - rmin) / gamma);
      R[i * w + j] = cost + rmin - gamma * std::log(s);
    }
  }
  return R[n * w + m];
}

void ImitationWindow::Reset(int size, const Eigen::Vector3d& p) {
  pts_.assign(static_cast<size_t>(std::max(size, 2)), p);
  head_ = 0;
}

void ImitationWindow::Push(const Eigen::Vector3d& p) {
  pts_[head_] = p;
  head_ = (head_ + 1) % static_cast<int>(pts_.size());
}

void ImitationWindow::Ordered(std::vector<double>* out) const {
  const int n = size();
  out->resize(static_cast<size_t>(3 * n));
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = pts_[(head_ + i) % n];
    for (int c = 0; c < 3; ++c) (*out)[3 * i + c] = p(c);
  }
}

double ImitationReward(const DemoSet& demos, const ImitationWindow& window,
                       const Eigen::Vector3d& current, double gamma, std::vector<double>* scratch) {
  if (demos.paths.empty()) return 0.0;
  // (1) nearest demo point to the oldest window point.
  const Eigen::Vector3d& old = window.oldest();
  int best_j = 0, best_k = 0;
  double best = std::numeric_limits<double>::infinity();
  for (size_t j = 0; j < demos.paths.size(); ++j) {
    const auto& P = demos.paths[j];
    for (int k = 0; k < P.rows(); ++k) {
      const double d = (P.row(k).transpose() - old).squaredNorm();
      if (d < best) best = d, best_j = static_cast<int>(j), best_k = k;
    }
  }
  // (2) within that demo, from k on (towards the goal: assembly order), nearest to current.
  const auto& P = demos.paths[best_j];
  int k2 = best_k;
  best = std::numeric_limits<double>::infinity();
  for (int k = best_k; k < P.rows(); ++k) {
    const double d = (P.row(k).transpose() - current).squaredNorm();
    if (d < best) best = d, k2 = k;
  }
  // (3) the reference segment P[k..k2] (point k twice when k2 == k).
  static thread_local std::vector<double> seg, win;
  const int m = std::max(2, k2 - best_k + 1);
  seg.resize(static_cast<size_t>(3 * m));
  for (int i = 0; i < m; ++i) {
    const int row = std::min(best_k + i, k2);
    for (int c = 0; c < 3; ++c) seg[3 * i + c] = P(row, c);
  }
  // (4) the robot's window without its oldest point, plus the current point.
  window.Ordered(&win);
  const int n = window.size();
  std::copy(win.begin() + 3, win.end(), win.begin());
  for (int c = 0; c < 3; ++c) win[3 * (n - 1) + c] = current(c);
  const double sdtw = SoftDtw(win.data(), n, seg.data(), m, gamma, scratch);
  // (5) closeness times progress along the demo.
  const double progress = static_cast<double>(best_k + 1) / static_cast<double>(P.rows());
  return (1.0 - std::tanh(sdtw)) * progress;
}

void SaveDemos(const DemoSet& demos, const std::string& path) {
  IWM_CHECK(!demos.paths.empty(), "sim.save_demos: no demonstrations to save");
  const int n = static_cast<int>(demos.paths.size()), T = demos.length;
  std::vector<double> data(static_cast<size_t>(n) * T * 3);
  for (int j = 0; j < n; ++j)
    for (int t = 0; t < T; ++t)
      for (int c = 0; c < 3; ++c)  // stored in disassembly order, as generated
        data[(static_cast<size_t>(j) * T + t) * 3 + c] = demos.paths[j](T - 1 - t, c);
  TensorMap views;
  views["fingertip_pos"] = TensorView{DType::kF64, {n, T, 3}, data.data()};
  SaveSafetensors(path, views,
                  {{"assembly_id", demos.assembly_id},
                   {"order", "disassembly (index 0 = inserted)"},
                   {"frame", "fingertip position relative to the inserted fingertip position, m"},
                   {"attempts", std::to_string(demos.attempts)}});
}

std::shared_ptr<DemoSet> LoadDemos(const std::string& path) {
  auto f = SafetensorsFile::Open(path);
  auto out = std::make_shared<DemoSet>();
  IWM_CHECK(f->Has("fingertip_pos"), "sim.load_demos: ", path, ": no tensor fingertip_pos");
  const TensorView& t = f->Get("fingertip_pos");
  IWM_CHECK(t.dtype == DType::kF64 && t.shape.size() == 3 && t.shape[2] == 3,
            "sim.load_demos: ", path, ": fingertip_pos must be F64 N x T x 3 (got ",
            ShapeString(t.shape), ")");
  IWM_CHECK(t.shape[0] <= kMaxDemos && t.shape[1] <= kMaxDemoLength, "sim.load_demos: ", path,
            ": fingertip_pos has shape ", ShapeString(t.shape), " (expected at most ", kMaxDemos,
            " paths of at most ", kMaxDemoLength, " points)");
  const int n = static_cast<int>(t.shape[0]), T = static_cast<int>(t.shape[1]);
  IWM_CHECK(n > 0 && T > 1, "sim.load_demos: ", path, ": empty demonstrations");
  const double* v = static_cast<const double*>(t.data);
  const size_t count = static_cast<size_t>(n) * T * 3;
  for (size_t i = 0; i < count; ++i)
    IWM_CHECK(std::isfinite(v[i]), "sim.load_demos: ", path, ": fingertip_pos[", i / (3 * T) + 1,
              "][", i / 3 % T + 1, "][", i % 3 + 1, "] is ", v[i],
              " (expected finite positions in metres)");
  out->length = T;
  auto it = f->metadata().find("assembly_id");
  if (it != f->metadata().end()) out->assembly_id = it->second;
  it = f->metadata().find("attempts");
  if (it != f->metadata().end()) out->attempts = std::atoi(it->second.c_str());
  out->paths.resize(n);
  for (int j = 0; j < n; ++j) {
    out->paths[j].resize(T, 3);
    for (int s = 0; s < T; ++s)
      for (int c = 0; c < 3; ++c)  // reversed: assembly order
        out->paths[j](T - 1 - s, c) = v[(static_cast<size_t>(j) * T + s) * 3 + c];
  }
  return out;
}

}  // namespace iwm::sim
