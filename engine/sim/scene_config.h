// SceneConfig: every number of the insertion scene, with AutoMate's original release
// (IsaacGymEnvs `automate` branch, insertion-env.md) as the defaults. scenes/automate.lua
// spells out the same values; iwm.sim.scene(file) reads a scene file into this struct.
// Frames: world = robot base frame, z up; the table top is the plane z = table_z.
// Units: SI (m, s, kg, N, rad).
#pragma once

#include <array>
#include <string>

namespace iwm::sim {

using Vec6d = std::array<double, 6>;

struct SceneConfig {
  std::string name = "automate";
  // timing
  double control_dt = 1.0 / 60.0;  // policy / control period (AM-IGE: 60 Hz)
  int episode_steps = 128;         // AM-IGE max_episode_length
  // integrator
  std::string integrator = "cpodes";  // cpodes | semi_explicit_euler2 | rk_merson
  double accuracy = 1e-3;
  double max_step = 2e-3;           // always capped (native-stack.md 10.3)
  bool integrator_restart = false;  // restart the integrator at every target change
  // Stall guard: more integrator step attempts than this in one control step end the episode
  // as diverged ("integrator stalled"); a normal control step takes 10-20.
  int max_steps_per_control = 5000;
  // CPodes' internal step limit (mxstep, 500 steps per call) reached in a control step that
  // needs ~9 steps at max_step (a stiff contact: the error control takes ~30 us steps) ends
  // the episode as diverged when true; when false (the default) the integration goes on,
  // error-controlled, and only the stall guard above ends it (docs/sim.md: on AutoMate 00648
  // the rule ended 13-28 points of successful insertions).
  bool step_limit_diverges = false;
  // robot
  std::string urdf = "models/franka_panda/panda.urdf";  // relative to the source tree
  std::string ee_link = "panda_fingertip_centered";
  std::string hand_link = "panda_hand";
  std::array<double, 7> q_reset = {0, 0, 0, -1.870, 0, 1.8675, 0.7854};
  double joint_stop_stiffness = 1e4, joint_stop_dissipation = 1.0;
  // controller: tau = J^T (Kp e - Kd v) at the fingertip frame (AM-IGE gains)
  Vec6d kp = {1000, 1000, 1000, 50, 50, 50};  // (x, y, z, rx, ry, rz)
  Vec6d kd = {63.2, 63.2, 63.2, 1.41, 1.41, 1.41};
  double torque_limit = 100.0;  // |tau_i| cap (also the URDF effort if smaller)
  bool use_effort_limits = true;
  bool null_space = false;  // AM-IGE asks for it but never applies it
  double kp_null = 1.0, kd_null = 2.0;
  std::array<double, 7> q_null = {0, 0, 0, -1.870, 0, 1.8675, 0.7854};
  bool plug_weight_feedforward = true;  // ours: cancels the held plug's weight at the hand
  // actions
  double pos_action_scale = 0.01;  // m per unit action
  double rot_action_scale = 0.01;  // rad per unit action
  // table and socket
  double table_z = 0.0;
  double socket_x = 0.5, socket_y = 0.0;
  double socket_xy_range = 0.10;    // +- uniform per axis
  double socket_z_offset = 0.1435;  // above the table top
  double socket_yaw_range = 0.0;    // +- uniform (rad); AM-IGE: upright
  // plug reset
  double plug_xy_noise = 0.02;       // +- uniform, only when the plug is clear of the socket
  double reset_extra_height = 0.01;  // hardest displacement = disassembly_dist + this
  int settle_steps = 6;              // control steps held still after placing (0.1 s)
  double ik_damping = 0.1;           // DLS lambda (AM-IL)
  int ik_iterations = 200;
  // plug
  double plug_density = 8000.0;  // used when the assembly gives no mass
  double plug_linear_damping = 0.5, plug_angular_damping = 0.5;  // 1/s (AM-IGE)
  // grasp bushing between hand and plug: (rx, ry, rz, x, y, z); grasp = false frees the plug
  bool grasp = true;
  Vec6d bushing_stiffness = {20, 20, 20, 5000, 5000, 5000};  // N·m/rad, N/m
  Vec6d bushing_damping = {0.03, 0.03, 0.03, 20, 20, 20};
  // SDF contact (plug points vs socket SDF and the table)
  double contact_stiffness = 2000.0;  // N/m per sample point
  double contact_dissipation = 2.0;   // s/m (Hunt-Crossley)
  double socket_friction = 0.5;       // AM-IGE plug & socket
  double table_friction = 0.3;
  double friction_v_eps = 0.01;  // m/s, regularisation of Coulomb friction
  // observation noise, resampled every step (AM-IGE apply_obs_noise)
  double obs_pos_noise = 0.002;   // +- m per axis
  double obs_rot_noise = 0.0873;  // +- rad per Euler angle (5 deg)
  // How the fingertip orientation is observed: "relative" (default): the quaternion of the
  // fingertip relative to its nominal inserted orientation (upright socket, the assembly's
  // grasp), near identity all through the task, so w stays near 1 and the sign
  // canonicalisation w >= 0 never flips; "world": the world-frame quaternion with w >= 0
  // (AutoMate's; a gripper pointing down has w ~ 0 and the observation flips sign there).
  std::string obs_rotation = "relative";
  // What the policy is given of the noisy socket pose (obs 15..21, and the goal offset 22..24
  // derived from it): "none" (default, AutoMate's): this step's sample; "mean": the running
  // mean of the samples since reset (positions averaged; orientations as the normalised sum
  // of the sample quaternions, each sign-aligned to the first), as a pose estimator on a
  // real robot filters a static socket. Ours, not the paper's: with a long plug the +-5 deg
  // rotation noise moves the observed goal by millimetres every step (docs/sim.md). "table":
  // the mean, with the orientation reduced to its yaw: the socket stands on the horizontal
  // table, so its roll and pitch are zero (that noise then never reaches the goal block).
  std::string obs_socket_filter = "none";
  // success / engagement (AM-IGE check_plug_inserted_in_socket)
  double keypoint_scale = 1.0;  // m, 4 keypoints along the plug z
  double success_keypoint_thresh = 0.02;
  double success_height_fraction = 1.0;  // h < fraction * disassembly_dist
  double engage_keypoint_thresh = 0.04;
  double engage_height_fraction = 1.0;
  // imitation (AM-IGE get_imitation_reward_from_dtw)
  int imitation_window = 10;
  double soft_dtw_gamma = 0.01;
  // divergence: the env resets with a recorded reason
  double max_speed = 5.0;         // m/s of the plug or fingertip
  double max_penetration = 0.01;  // m
  // disassembly demonstrations (AM-IGE automate_task_disassemble)
  Vec6d demo_kp = {300, 300, 300, 50, 50, 50};
  Vec6d demo_kd = {34, 34, 34, 1.4, 1.4, 1.4};
  double demo_lift_factor = 3.0;    // lift by factor * disassembly_dist
  double demo_lift_time = 1.0;      // s (AM-IGE: 60 sim steps at 1/60)
  double demo_random_pos = 0.05;    // +- m per axis around grasp + 5 cm z
  double demo_random_rot = 0.1745;  // +- rad per Euler angle (10 deg)
  double demo_random_time = 2.0;    // s (120 steps)

  void Validate() const;  // throws iwm::Error naming the bad field
};

}  // namespace iwm::sim
