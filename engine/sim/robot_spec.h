// RobotSpec: a robot read from a URDF (urdfdom), checked and reduced to what the simulator
// needs: a tree of links (mass, centre of mass, inertia re-expressed in the link frame) and
// the joints between them (revolute, continuous, prismatic, fixed). Geometry primitives are
// kept for rendering. Owner: whoever builds a scene; immutable once loaded; thread-safe to read.
// Units: metres, kilograms, radians. Frames: X_PJ is the joint frame in its parent link frame;
// the child link frame coincides with the joint frame at q = 0 (URDF convention).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/pose.h"

namespace iwm::sim {

enum class JointType { kRevolute, kContinuous, kPrismatic, kFixed };

struct ShapeSpec {
  enum class Kind { kBox, kCylinder, kSphere, kMesh } kind = Kind::kBox;
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  // box: full sizes; cylinder: (r, r, length)
  std::string mesh_file;                           // kMesh only (path as written)
  Eigen::Vector3d mesh_scale = Eigen::Vector3d::Ones();
  Pose X_LS;  // shape frame in the link frame
};

struct LinkSpec {
  std::string name;
  double mass = 0.0;
  Eigen::Vector3d com_L = Eigen::Vector3d::Zero();          // centre of mass in the link frame
  Eigen::Matrix3d inertia_com_L = Eigen::Matrix3d::Zero();  // about the COM, link axes
  std::vector<ShapeSpec> visuals;
  int parent_joint = -1;  // index into RobotSpec::joints, -1 for the root
};

struct JointSpec {
  std::string name;
  JointType type = JointType::kFixed;
  int parent_link = -1, child_link = -1;
  Pose X_PJ;                                        // joint frame in the parent link frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit, joint frame
  bool has_limits = false;
  double lower = 0.0, upper = 0.0, effort = 0.0, velocity = 0.0, damping = 0.0;
};

struct RobotSpec {
  std::string name;
  std::string source;           // file name, for messages
  std::vector<LinkSpec> links;  // root first, then depth-first (a parent before its children)
  std::vector<JointSpec> joints;

  int FindLink(const std::string& name) const;   // -1 if absent
  int FindJoint(const std::string& name) const;  // -1 if absent
};

// Parses and checks a URDF file / string. Errors name the file and the element:
// "urdf: <file>: joint 'j2' ... (got ..., expected ...)".
RobotSpec LoadUrdf(const std::string& path);
RobotSpec ParseUrdf(const std::string& xml, const std::string& source_name);

// The same, re-expressed: the spatial inertia of a URDF <inertial> (mass m, COM frame X_LC,
// inertia I_C about the COM in C axes) as (com_L, I about the COM in link axes).
void ReexpressInertia(const Pose& X_LC, const Eigen::Matrix3d& I_C, Eigen::Vector3d* com_L,
                      Eigen::Matrix3d* I_com_L);

}  // namespace iwm::sim
