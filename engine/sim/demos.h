// Disassembly demonstrations and AutoMate's imitation term.
// - DemoSet: N fingertip paths relative to the goal (inserted) fingertip position, in
//   ASSEMBLY order (index 0 = far from the socket, T-1 = inserted): the disassembly paths the
//   simulator generated, reversed. Stored in safetensors as generated (disassembly order) with
//   the arm joints and plug positions; LoadDemos reverses.
// - ImitationWindow + ImitationReward: AutoMate's get_imitation_reward_from_dtw with the
//   choices documented in docs/sim.md (insertion-env.md section 9 lists the contradictions):
//   nearest demo point to the oldest window point -> (demo j, index k); nearest index k' >= k
//   in demo j to the current point; soft-DTW (gamma, squared Euclidean cost) between the last
//   W points and demo j[k..k']; r = (1 - tanh(sdtw)) * (k + 1) / T.
// Threading: a DemoSet is immutable and shared; a window belongs to one env.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

namespace iwm::sim {

struct DemoSet {
  std::string assembly_id;
  int length = 0;  // T points per path
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> paths;  // assembly order
  int attempts = 0;  // generation attempts (successes = paths)
};

void SaveDemos(const DemoSet& demos, const std::string& path);
std::shared_ptr<DemoSet> LoadDemos(const std::string& path);

// Soft-DTW (Cuturi & Blondel) between a (n x 3) and b (m x 3), squared Euclidean cost.
double SoftDtw(const double* a, int n, const double* b, int m, double gamma,
               std::vector<double>* scratch);

class ImitationWindow {
 public:
  void Reset(int size, const Eigen::Vector3d& p);  // fills the window with p
  void Push(const Eigen::Vector3d& p);             // drops the oldest
  const Eigen::Vector3d& oldest() const { return pts_[head_]; }
  // The W points oldest-first, written to out (W x 3, row-major).
  void Ordered(std::vector<double>* out) const;
  int size() const { return static_cast<int>(pts_.size()); }

 private:
  std::vector<Eigen::Vector3d> pts_;
  int head_ = 0;
};

// Imitation reward for the window whose newest point is `current` (all relative to the goal
// fingertip position). `scratch` avoids allocation per call.
double ImitationReward(const DemoSet& demos, const ImitationWindow& window,
                       const Eigen::Vector3d& current, double gamma, std::vector<double>* scratch);

}  // namespace iwm::sim
