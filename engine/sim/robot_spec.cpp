#include "sim/robot_spec.h"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <map>
#include <mutex>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::sim {
namespace {

// Captures urdfdom's console_bridge messages so a parse failure can say why.
class CaptureHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!messages.empty()) messages += "; ";
      messages += text;
    }
    errors = errors || level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR;
  }
  std::string messages;
  bool errors = false;  // urdfdom reports some defects (a mass "nan") and goes on with 0
};

std::mutex g_parse_mu;  // console_bridge's handler is process-global

Pose ToPose(const urdf::Pose& p) {
  double r, pi, y;
  p.rotation.getRPY(r, pi, y);
  return Pose(Eigen::Vector3d(p.position.x, p.position.y, p.position.z), QuatFromRpy(r, pi, y));
}

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }
constexpr size_t kMaxUrdfLinks = 1024;

ShapeSpec ToShape(const urdf::Visual& v, const std::string& where) {
  ShapeSpec s;
  s.X_LS = ToPose(v.origin);
  IWM_CHECK(v.geometry != nullptr, where, ": visual without geometry");
  switch (v.geometry->type) {
    case urdf::Geometry::BOX: {
      auto b = std::dynamic_pointer_cast<urdf::Box>(v.geometry);
      s.kind = ShapeSpec::Kind::kBox;
      s.size = Eigen::Vector3d(b->dim.x, b->dim.y, b->dim.z);
      break;
    }
    case urdf::Geometry::CYLINDER: {
      auto c = std::dynamic_pointer_cast<urdf::Cylinder>(v.geometry);
      s.kind = ShapeSpec::Kind::kCylinder;
      s.size = Eigen::Vector3d(c->radius, c->radius, c->length);
      break;
    }
    case urdf::Geometry::SPHERE: {
      auto c = std::dynamic_pointer_cast<urdf::Sphere>(v.geometry);
      s.kind = ShapeSpec::Kind::kSphere;
      s.size = Eigen::Vector3d::Constant(c->radius);
      break;
    }
    case urdf::Geometry::MESH: {
      auto m = std::dynamic_pointer_cast<urdf::Mesh>(v.geometry);
      s.kind = ShapeSpec::Kind::kMesh;
      s.mesh_file = m->filename;
      s.mesh_scale = Eigen::Vector3d(m->scale.x, m->scale.y, m->scale.z);
      break;
    }
    default:
      Fail(where, ": unsupported geometry type ", static_cast<int>(v.geometry->type));
  }
  IWM_CHECK(Finite(s.size) && (s.kind == ShapeSpec::Kind::kMesh || s.size.minCoeff() > 0), where,
            ": geometry sizes must be positive and finite");
  return s;
}

void CheckInertia(const LinkSpec& l, const std::string& where) {
  IWM_CHECK(std::isfinite(l.mass) && l.mass >= 0, where, ": mass must be >= 0 (got ", l.mass, ")");
  if (l.mass == 0) return;
  IWM_CHECK(l.inertia_com_L.allFinite(), where, ": inertia is not finite");
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(l.inertia_com_L);
  const Eigen::Vector3d ev = es.eigenvalues();
  IWM_CHECK(ev.minCoeff() > 0, where, ": inertia is not positive definite (smallest principal ",
            "moment ", ev.minCoeff(), ", expected > 0)");
  // Triangle inequality of principal moments, with a little slack for rounding.
  const double slack = 1e-9 + 1e-6 * ev.maxCoeff();
  IWM_CHECK(ev(0) + ev(1) + slack >= ev(2), where,
            ": principal moments violate the triangle inequality (got ", ev.transpose(), ")");
}

}  // namespace

void ReexpressInertia(const Pose& X_LC, const Eigen::Matrix3d& I_C, Eigen::Vector3d* com_L,
                      Eigen::Matrix3d* I_com_L) {
  const Eigen::Matrix3d R = X_LC.q.toRotationMatrix();
  *com_L = X_LC.p;
  *I_com_L = R * I_C * R.transpose();
}

int RobotSpec::FindLink(const std::string& n) const {
  for (size_t i = 0; i < links.size(); ++i)
    if (links[i].name == n) return static_cast<int>(i);
  return -1;
}

int RobotSpec::FindJoint(const std::string& n) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == n) return static_cast<int>(i);
  return -1;
}

RobotSpec ParseUrdf(const std::string& xml, const std::string& source) {
  urdf::ModelInterfaceSharedPtr model;
  std::string why;
  {
    std::lock_guard<std::mutex> lock(g_parse_mu);
    CaptureHandler capture;
    console_bridge::OutputHandler* previous = console_bridge::getOutputHandler();
    console_bridge::useOutputHandler(&capture);
    try {
      model = urdf::parseURDF(xml);
    } catch (const std::exception& e) {
      capture.messages += e.what();
      model = nullptr;
    }
    console_bridge::useOutputHandler(previous);
    why = capture.messages;
    if (capture.errors) model = nullptr;  // its errors are ours, not a model with defaults
  }
  IWM_CHECK(model != nullptr, "urdf: ", source, ": not a valid URDF (",
            why.empty() ? "parser gave no reason" : why, ")");
  // The tree is walked recursively below: a bound on its size keeps a hostile file's chain of
  // links from exhausting the stack (a robot arm has tens).
  IWM_CHECK(model->links_.size() <= kMaxUrdfLinks, "urdf: ", source, ": ", model->links_.size(),
            " links (expected at most ", kMaxUrdfLinks, ")");
  RobotSpec spec;
  spec.name = model->getName();
  spec.source = source;
  auto root = model->getRoot();
  IWM_CHECK(root != nullptr, "urdf: ", source, ": no root link");

  std::function<void(const urdf::LinkConstSharedPtr&, int)> visit =
      [&](const urdf::LinkConstSharedPtr& link, int parent_joint) {
        const std::string where = "urdf: " + source + ": link '" + link->name + "'";
        LinkSpec l;
        l.name = link->name;
        l.parent_joint = parent_joint;
        if (link->inertial) {
          const auto& in = *link->inertial;
          l.mass = in.mass;
          Eigen::Matrix3d I;
          I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
          ReexpressInertia(ToPose(in.origin), I, &l.com_L, &l.inertia_com_L);
          IWM_CHECK(Finite(l.com_L), where, ": inertial origin is not finite");
        }
        CheckInertia(l, where);
        for (const auto& v : link->visual_array)
          if (v) l.visuals.push_back(ToShape(*v, where));
        const int link_index = static_cast<int>(spec.links.size());
        spec.links.push_back(l);
        if (parent_joint >= 0) spec.joints[parent_joint].child_link = link_index;
        for (const auto& jp : link->child_joints) {
          const urdf::Joint& j = *jp;
          const std::string jwhere = "urdf: " + source + ": joint '" + j.name + "'";
          JointSpec js;
          js.name = j.name;
          js.parent_link = link_index;
          js.X_PJ = ToPose(j.parent_to_joint_origin_transform);
          IWM_CHECK(Finite(js.X_PJ.p) && js.X_PJ.q.coeffs().allFinite(), jwhere,
                    ": origin is not finite");
          switch (j.type) {
            case urdf::Joint::REVOLUTE:
              js.type = JointType::kRevolute;
              break;
            case urdf::Joint::CONTINUOUS:
              js.type = JointType::kContinuous;
              break;
            case urdf::Joint::PRISMATIC:
              js.type = JointType::kPrismatic;
              break;
            case urdf::Joint::FIXED:
              js.type = JointType::kFixed;
              break;
            default:
              Fail(jwhere, ": unsupported joint type (got ",
                   j.type == urdf::Joint::FLOATING ? "floating"
                   : j.type == urdf::Joint::PLANAR ? "planar"
                                                   : "unknown",
                   ", expected revolute, continuous, prismatic or fixed)");
          }
          if (js.type != JointType::kFixed) {
            Eigen::Vector3d a(j.axis.x, j.axis.y, j.axis.z);
            IWM_CHECK(Finite(a) && a.norm() > 1e-9, jwhere, ": axis must be non-zero (got ",
                      a.transpose(), ")");
            js.axis = a.normalized();
          }
          if (j.limits && js.type != JointType::kFixed && js.type != JointType::kContinuous) {
            js.has_limits = true;
            js.lower = j.limits->lower;
            js.upper = j.limits->upper;
            js.effort = j.limits->effort;
            js.velocity = j.limits->velocity;
            IWM_CHECK(std::isfinite(js.lower) && std::isfinite(js.upper) && js.lower < js.upper,
                      jwhere, ": limit lower must be below upper (got ", js.lower, " and ",
                      js.upper, ")");
            IWM_CHECK(js.effort >= 0, jwhere, ": limit effort must be >= 0 (got ", js.effort, ")");
          } else if (j.limits && js.type == JointType::kContinuous) {
            js.effort = j.limits->effort;
            js.velocity = j.limits->velocity;
          }
          if (j.dynamics) js.damping = j.dynamics->damping;
          IWM_CHECK(js.damping >= 0, jwhere, ": damping must be >= 0 (got ", js.damping, ")");
          const int ji = static_cast<int>(spec.joints.size());
          spec.joints.push_back(js);
          auto child = model->getLink(j.child_link_name);
          IWM_CHECK(child != nullptr, jwhere, ": child link '", j.child_link_name, "' not found");
          visit(child, ji);
        }
      };
  visit(root, -1);
  // A link that moves must have mass, or the mass matrix is singular.
  for (const auto& j : spec.joints) {
    if (j.type == JointType::kFixed) continue;
    double subtree_mass = 0;
    std::function<void(int)> add = [&](int li) {
      subtree_mass += spec.links[li].mass;
      for (size_t k = 0; k < spec.joints.size(); ++k)
        if (spec.joints[k].parent_link == li) add(spec.joints[k].child_link);
    };
    add(j.child_link);
    IWM_CHECK(subtree_mass > 0, "urdf: ", source, ": joint '", j.name,
              "' moves links with no mass (child link '", spec.links[j.child_link].name,
              "' needs an <inertial>)");
  }
  return spec;
}

RobotSpec LoadUrdf(const std::string& path) {
  std::string xml;
  try {
    xml = ReadFile(path);
  } catch (const std::exception& e) {
    Fail("urdf: cannot read '", path, "' (", e.what(), ")");
  }
  return ParseUrdf(xml, path);
}

}  // namespace iwm::sim
