#include "sim/scene_config.h"

#include <cmath>

#include "core/error.h"
#include "sim/geometry.h"

namespace iwm::sim {
namespace {

void Positive(double v, const char* name) {
  IWM_CHECK(std::isfinite(v) && v > 0, "sim.scene: ", name, " must be > 0 (got ", v, ")");
}
void NonNegative(double v, const char* name) {
  IWM_CHECK(std::isfinite(v) && v >= 0, "sim.scene: ", name, " must be >= 0 (got ", v, ")");
}
void Finite(double v, const char* name) {
  IWM_CHECK(std::isfinite(v), "sim.scene: ", name, " must be finite (got ", v, ")");
}

}  // namespace

void SceneConfig::Validate() const {
  Positive(control_dt, "control_dt");
  IWM_CHECK(episode_steps > 0, "sim.scene: episode_steps must be > 0 (got ", episode_steps, ")");
  IWM_CHECK(
      integrator == "cpodes" || integrator == "semi_explicit_euler2" || integrator == "rk_merson",
      "sim.scene: integrator must be cpodes, semi_explicit_euler2 or rk_merson (got '", integrator,
      "')");
  Positive(accuracy, "accuracy");
  Positive(max_step, "max_step");
  IWM_CHECK(max_steps_per_control >= 1,
            "sim.scene: integrator.max_steps_per_control must be >= 1 (got ", max_steps_per_control,
            ")");
  IWM_CHECK(max_step <= 0.005, "sim.scene: max_step must be <= 0.005 s so contact cannot ",
            "tunnel (got ", max_step, ")");
  for (int i = 0; i < 6; ++i) {
    NonNegative(kp[i], "kp");
    NonNegative(kd[i], "kd");
    NonNegative(demo_kp[i], "demo_kp");
    NonNegative(demo_kd[i], "demo_kd");
    NonNegative(bushing_stiffness[i], "bushing_stiffness");
    NonNegative(bushing_damping[i], "bushing_damping");
  }
  for (int i = 0; i < 7; ++i) {
    Finite(q_reset[i], "q_reset");
    Finite(q_null[i], "q_null");
  }
  Positive(torque_limit, "torque_limit");
  NonNegative(kp_null, "kp_null");
  NonNegative(kd_null, "kd_null");
  Positive(pos_action_scale, "pos_action_scale");
  Positive(rot_action_scale, "rot_action_scale");
  Finite(table_z, "table_z");
  Finite(socket_x, "socket_x");
  Finite(socket_y, "socket_y");
  NonNegative(socket_xy_range, "socket_xy_range");
  Finite(socket_z_offset, "socket_z_offset");
  NonNegative(socket_yaw_range, "socket_yaw_range");
  NonNegative(plug_xy_noise, "plug_xy_noise");
  NonNegative(reset_extra_height, "reset_extra_height");
  IWM_CHECK(settle_steps >= 0, "sim.scene: settle_steps must be >= 0 (got ", settle_steps, ")");
  NonNegative(ik_damping, "ik_damping");
  IWM_CHECK(ik_iterations > 0, "sim.scene: ik_iterations must be > 0 (got ", ik_iterations, ")");
  Positive(plug_density, "plug_density");
  NonNegative(plug_linear_damping, "plug_linear_damping");
  NonNegative(plug_angular_damping, "plug_angular_damping");
  Positive(contact_stiffness, "contact_stiffness");
  NonNegative(contact_dissipation, "contact_dissipation");
  NonNegative(socket_friction, "socket_friction");
  NonNegative(table_friction, "table_friction");
  Positive(friction_v_eps, "friction_v_eps");
  NonNegative(obs_pos_noise, "obs_pos_noise");
  NonNegative(obs_rot_noise, "obs_rot_noise");
  IWM_CHECK(obs_rotation == "relative" || obs_rotation == "world",
            "sim.scene: observation.rotation must be 'relative' or 'world' (got '", obs_rotation,
            "')");
  IWM_CHECK(
      obs_socket_filter == "none" || obs_socket_filter == "mean" || obs_socket_filter == "table",
      "sim.scene: observation.socket_filter must be 'none', 'mean' or 'table' (got '",
      obs_socket_filter, "')");
  Positive(keypoint_scale, "keypoint_scale");
  Positive(success_keypoint_thresh, "success_keypoint_thresh");
  Positive(success_height_fraction, "success_height_fraction");
  Positive(engage_keypoint_thresh, "engage_keypoint_thresh");
  Positive(engage_height_fraction, "engage_height_fraction");
  IWM_CHECK(imitation_window >= 2, "sim.scene: imitation_window must be >= 2 (got ",
            imitation_window, ")");
  Positive(soft_dtw_gamma, "soft_dtw_gamma");
  Positive(max_speed, "max_speed");
  Positive(max_penetration, "max_penetration");
  Positive(demo_lift_factor, "demo_lift_factor");
  Positive(demo_lift_time, "demo_lift_time");
  NonNegative(demo_random_pos, "demo_random_pos");
  NonNegative(demo_random_rot, "demo_random_rot");
  Positive(demo_random_time, "demo_random_time");
}

void ContactAssembly::Check() const {
  const std::string who = "sim: assembly '" + id + "'";
  IWM_CHECK(plug_points.rows() > 0, who, ": no plug sample points");
  IWM_CHECK(plug_points.allFinite(), who, ": plug sample points are not finite");
  IWM_CHECK(socket_sdf != nullptr, who, ": no socket SDF");
  IWM_CHECK(plug_sdf != nullptr, who, ": no plug SDF");
  IWM_CHECK(std::isfinite(disassembly_dist) && disassembly_dist > 0, who,
            ": disassembly distance must be > 0 (got ", disassembly_dist, ")");
  IWM_CHECK(std::isfinite(plug_mass) && plug_mass > 0, who, ": plug mass must be > 0 (got ",
            plug_mass, ")");
  IWM_CHECK(plug_inertia.allFinite() && plug_inertia.trace() > 0, who,
            ": plug inertia must be positive");
  IWM_CHECK(X_plug_hand.p.allFinite() && X_plug_hand.q.coeffs().allFinite(), who,
            ": grasp pose is not finite");
  IWM_CHECK(std::isfinite(plug_width) && plug_width > 0, who, ": plug width must be > 0 (got ",
            plug_width, ")");
}

}  // namespace iwm::sim
