#include "render/demo_scene.h"

#include "core/error.h"
#include "render/primitives.h"

namespace iwm::render {
namespace {
Pose At(double x, double y, double z) {
  return Pose(Eigen::Vector3d(x, y, z), Eigen::Quaterniond::Identity());
}
}  // namespace

DemoScene MakeInsertionDemoScene(const DemoSceneOptions& o) {
  IWM_CHECK(o.detail >= 1 && o.detail <= 8, "iwm.render.demo_scene: detail must be in 1..8 (got ",
            o.detail, ")");
  IWM_CHECK(o.plug_radius_m > 0 && o.hole_radius_m > o.plug_radius_m && o.plug_length_m > 0,
            "iwm.render.demo_scene: need 0 < plug radius < hole radius and a positive length");
  const int d = o.detail;
  DemoScene s;
  const double socket_h = 0.04;
  // Table top at z = 0 (a tessellated slab, as a visual mesh would be).
  s.table = s.scene.Add(MakeBox({1.0, 1.0, 0.04}, 8 * d), At(0, 0, -0.02), "table", 0);
  s.socket = s.scene.Add(MakeBlockWithHole({0.08, 0.08, socket_h}, o.hole_radius_m, 0.03, 64 * d),
                         Pose(), "socket", 0);
  // Gripper pointing down: hand z = world -z.
  const Eigen::Quaterniond down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  const double plug_bottom = socket_h + o.plug_gap_m;
  const double fingertip_z = plug_bottom + o.plug_length_m - 0.015;  // grasped 1.5 cm from the top
  s.X_WH = Pose(Eigen::Vector3d(0, 0, fingertip_z + 0.1034), down);
  s.plug = s.scene.Add(MakeCylinder(o.plug_radius_m, o.plug_length_m, 48 * d),
                       At(0, 0, plug_bottom), "plug", 0);
  // Fingers (the URDF's collision boxes) closed on the plug, and the hand body.
  const Eigen::Vector3d finger(0.021, 0.026, 0.054);
  const double y = o.plug_radius_m + finger.y() / 2;
  const Pose X_HL = At(0, y, 0.1034), X_HR = At(0, -y, 0.1034);
  // Finger boxes reach from z = 0.0584 (their joint) to the fingertip and a little beyond.
  const Pose box_offset = At(0, 0, 0.0584 + finger.z() / 2 - 0.1034);
  s.finger_left = s.scene.Add(MakeBox(finger, 2 * d), s.X_WH * X_HL * box_offset, "finger_left", 0);
  s.finger_right =
      s.scene.Add(MakeBox(finger, 2 * d), s.X_WH * X_HR * box_offset, "finger_right", 0);
  s.hand = s.scene.Add(MakeBox({0.06, 0.2, 0.066}, 5 * d), s.X_WH * At(0, 0, 0.033), "hand", 0);
  return s;
}

}  // namespace iwm::render
