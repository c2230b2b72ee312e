#include "sim/robot_builder.h"

#include "core/error.h"

namespace iwm::sim {
namespace {

SimTK::Vec3 V3(const Eigen::Vector3d& v) { return SimTK::Vec3(v.x(), v.y(), v.z()); }

// A rotation whose column `col` (0 = x, 2 = z) is the unit vector a.
SimTK::Rotation AxisFrame(const Eigen::Vector3d& a, int col) {
  const SimTK::UnitVec3 u(V3(a));
  return col == 2 ? SimTK::Rotation(u, SimTK::ZAxis) : SimTK::Rotation(u, SimTK::XAxis);
}

SimTK::Body::Rigid MakeBody(const LinkSpec& l) {
  const SimTK::Vec3 com = V3(l.com_L);
  const Eigen::Matrix3d& I = l.inertia_com_L;
  const SimTK::Inertia I_com(SimTK::Vec3(I(0, 0), I(1, 1), I(2, 2)),
                             SimTK::Vec3(I(0, 1), I(0, 2), I(1, 2)));
  // Simbody wants the inertia about the body origin: shift it from the mass centre.
  const SimTK::Inertia I_origin =
      l.mass > 0 ? I_com.shiftFromMassCenter(com, l.mass) : SimTK::Inertia(0);
  return SimTK::Body::Rigid(SimTK::MassProperties(l.mass, com, I_origin));
}

}  // namespace

SimTK::Transform ToTransform(const Pose& X) {
  const Eigen::Quaterniond q = X.q.normalized();
  return SimTK::Transform(SimTK::Rotation(SimTK::Quaternion(q.w(), q.x(), q.y(), q.z())), V3(X.p));
}

Pose ToPose(const SimTK::Transform& X) {
  const SimTK::Quaternion q = X.R().convertRotationToQuaternion();
  const SimTK::Vec3& p = X.p();
  return Pose(Eigen::Vector3d(p[0], p[1], p[2]), Eigen::Quaterniond(q[0], q[1], q[2], q[3]));
}

BuiltRobot BuildRobot(const RobotSpec& spec, SimTK::SimbodyMatterSubsystem& matter,
                      SimTK::GeneralForceSubsystem& forces, const SimTK::MobilizedBody& base,
                      const SimTK::Transform& X_base_root, const RobotBuildOptions& options) {
  IWM_CHECK(!spec.links.empty(), "urdf: ", spec.source, ": no links");
  for (const auto& [name, value] : options.locked)
    IWM_CHECK(spec.FindJoint(name) >= 0, "urdf: ", spec.source, ": locked joint '", name,
              "' is not in the model");
  BuiltRobot out;
  out.link_body.assign(spec.links.size(), SimTK::MobilizedBodyIndex());
  // Root: welded to the base.
  {
    SimTK::MobilizedBody::Weld root(matter.updMobilizedBody(base.getMobilizedBodyIndex()),
                                    X_base_root, MakeBody(spec.links[0]), SimTK::Transform());
    out.link_body[0] = root.getMobilizedBodyIndex();
  }
  for (size_t li = 1; li < spec.links.size(); ++li) {
    const LinkSpec& link = spec.links[li];
    const JointSpec& j = spec.joints[link.parent_joint];
    SimTK::MobilizedBody& parent = matter.updMobilizedBody(out.link_body[j.parent_link]);
    const SimTK::Transform X_PJ = ToTransform(j.X_PJ);
    const SimTK::Body::Rigid body = MakeBody(link);
    auto locked = options.locked.find(j.name);
    if (j.type == JointType::kFixed || locked != options.locked.end()) {
      SimTK::Transform X_JC;  // child frame in the joint frame at the locked position
      if (locked != options.locked.end()) {
        const double v = locked->second;
        if (j.type == JointType::kPrismatic)
          X_JC = SimTK::Transform(V3(j.axis * v));
        else if (j.type != JointType::kFixed)
          X_JC = SimTK::Transform(SimTK::Rotation(v, SimTK::UnitVec3(V3(j.axis))));
      }
      SimTK::MobilizedBody::Weld w(parent, X_PJ * X_JC, body, SimTK::Transform());
      out.link_body[li] = w.getMobilizedBodyIndex();
      continue;
    }
    const bool prismatic = j.type == JointType::kPrismatic;
    const SimTK::Transform X_JM(AxisFrame(j.axis, prismatic ? 0 : 2), SimTK::Vec3(0));
    SimTK::MobilizedBodyIndex index;
    if (prismatic) {
      SimTK::MobilizedBody::Slider m(parent, X_PJ * X_JM, body, X_JM);
      index = m.getMobilizedBodyIndex();
    } else {
      SimTK::MobilizedBody::Pin m(parent, X_PJ * X_JM, body, X_JM);
      index = m.getMobilizedBodyIndex();
    }
    out.link_body[li] = index;
    out.dof_body.push_back(index);
    out.dof_joint.push_back(link.parent_joint);
    out.lower.push_back(j.has_limits ? j.lower : -1e300);
    out.upper.push_back(j.has_limits ? j.upper : 1e300);
    out.effort.push_back(j.effort);
    const SimTK::MobilizedBody& mob = matter.getMobilizedBody(index);
    if (j.has_limits)
      SimTK::Force::MobilityLinearStop(forces, mob, SimTK::MobilizerQIndex(0),
                                       options.stop_stiffness, options.stop_dissipation, j.lower,
                                       j.upper);
    if (j.damping > 0)
      SimTK::Force::MobilityLinearDamper(forces, mob, SimTK::MobilizerUIndex(0), j.damping);
  }
  return out;
}

}  // namespace iwm::sim
