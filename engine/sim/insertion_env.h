// InsertionEnv: one insertion environment (AutoMate's assembly task): a Franka holding a plug
// above a socket. Reset samples the socket pose and places the plug at a displacement above
// its inserted pose (with xy noise when clear), the arm by IK on the grasp, then settles.
// Step applies a 6-D action in [-1, 1] as a delta of the current fingertip pose (AutoMate's
// scaling) and integrates one control period, then computes observations and reward terms.
// Owner: an EnvPool (or a test). Threading: one thread at a time per env; envs are independent.
// Frames: world = robot base, z up. Quaternions (x, y, z, w), w >= 0. Units SI.
#pragma once

#include <Eigen/Core>
#include <array>
#include <memory>
#include <string>

#include "core/pose.h"
#include "core/rng.h"
#include "sim/demos.h"
#include "sim/geometry.h"
#include "sim/robot_spec.h"
#include "sim/scene_config.h"
#include "sim/step_terms.h"

namespace iwm::sim {

class World;

constexpr int kObsDim = 24;
constexpr int kActionDim = 6;

// How resets are drawn (set per env by the curriculum).
struct ResetSpec {
  double disp_min = -1, disp_max = -1;  // plug displacement above the inserted pose (m);
                                        // < 0: the hardest, disassembly_dist + extra
  double xy_noise = -1;                 // < 0: the scene's plug_xy_noise
  bool socket_random = true;            // false: socket at the centre of its range
};

struct TruePoses {
  Pose fingertip, plug, socket, goal_plug, goal_fingertip, hand;
};

class InsertionEnv {
 public:
  InsertionEnv(std::shared_ptr<const SceneConfig> cfg, std::shared_ptr<const RobotSpec> robot,
               std::shared_ptr<const ContactAssembly> assembly, Rng rng);
  ~InsertionEnv();
  InsertionEnv(const InsertionEnv&) = delete;
  InsertionEnv& operator=(const InsertionEnv&) = delete;

  void SetReset(const ResetSpec& r);
  // SetReset's checks alone (a named error for a distribution SetReset would refuse).
  void CheckReset(const ResetSpec& r) const;
  const ResetSpec& reset_spec() const { return reset_; }
  void SetDemos(std::shared_ptr<const DemoSet> demos) { demos_ = std::move(demos); }

  void Reset();
  // action: 6 values in [-1, 1] (checked). Returns this step's terms.
  const StepTerms& Step(const double* action);
  // Moves the fingertip target to an absolute pose (scripted controllers and demos).
  const StepTerms& StepToTarget(const Pose& X_GE_target);

  // Draws the per-step socket noise from the env's rng; with the scene's socket_filter
  // "mean" / "table", obs 15..24 come from the running mean of the noisy samples since reset.
  void Observe(double* obs24);
  TruePoses Poses() const;
  const StepTerms& terms() const { return terms_; }
  int step_count() const { return steps_; }
  double initial_displacement() const { return disp_; }
  const ContactAssembly& assembly() const { return *asm_; }
  const SceneConfig& config() const { return *cfg_; }
  World& world() { return *world_; }
  Rng& rng() { return rng_; }
  Eigen::Matrix<double, 7, 1> ArmQ() const;
  const RobotSpec& robot() const { return *robot_; }
  Pose LinkPose(int link) const;  // robot link frame in the world (for rendering)

  // Places the plug at X_GP (arm by IK, fingertip target held) and settles; used by Reset
  // and the demo generator.
  void PlaceAt(const Pose& X_GP, int settle_steps);
  // Goal (inserted) plug and fingertip poses for the current socket.
  Pose GoalPlug() const;
  Pose GoalFingertip() const;

 private:
  void ComputeTerms();
  void CheckAction(const double* a) const;
  // The socket pose the policy is given: this step's noisy sample, or (socket_filter "mean")
  // the mean of all samples since reset, this one included; "table" keeps only the mean's
  // yaw (the socket stands on the table).
  Pose ObservedSocket(const Pose& noisy);

  std::shared_ptr<const SceneConfig> cfg_;
  std::shared_ptr<const ContactAssembly> asm_;
  std::shared_ptr<const RobotSpec> robot_;
  std::unique_ptr<World> world_;
  std::shared_ptr<const DemoSet> demos_;
  Rng rng_;
  ResetSpec reset_;
  StepTerms terms_;
  ImitationWindow window_;
  int steps_ = 0;
  long step_limit_hits0_ = 0;  // the world's step-limit count at the end of the last reset
  double disp_ = 0;
  // Running sums of the noisy socket samples since reset (socket_filter "mean" or "table").
  enum class SocketFilter { kNone, kMean, kTable };
  SocketFilter socket_filter_ = SocketFilter::kNone;
  int socket_samples_ = 0;
  Eigen::Vector3d socket_p_sum_ = Eigen::Vector3d::Zero();
  Eigen::Vector4d socket_q_sum_ = Eigen::Vector4d::Zero();
  Points3 scratch_p_, scratch_g_, near_p_, near_g_;
  Eigen::VectorXd scratch_d_, near_d_;
};

}  // namespace iwm::sim
