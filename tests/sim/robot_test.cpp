// URDF reading and the URDF -> Simbody builder: our Franka model, inertia re-expression,
// bad and unsupported URDFs.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "sim/robot_spec.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";

std::string Wrap(const std::string& body) {
  return "<?xml version=\"1.0\"?><robot name=\"r\">" + body + "</robot>";
}

const char* kLinkA =
    "<link name=\"a\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" "
    "iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>";

TEST(RobotSpec, LoadsOurFrankaModel) {
  const RobotSpec r = LoadUrdf(kPanda);
  EXPECT_EQ(r.links.size(), 12u);
  EXPECT_EQ(r.links[0].name, "panda_link0");
  int revolute = 0, prismatic = 0, fixed = 0;
  for (const auto& j : r.joints) {
    revolute += j.type == JointType::kRevolute;
    prismatic += j.type == JointType::kPrismatic;
    fixed += j.type == JointType::kFixed;
  }
  EXPECT_EQ(revolute, 7);
  EXPECT_EQ(prismatic, 2);
  EXPECT_EQ(fixed, 2);
  const JointSpec& j4 = r.joints[r.FindJoint("panda_joint4")];
  EXPECT_DOUBLE_EQ(j4.lower, -3.0718);
  EXPECT_DOUBLE_EQ(j4.upper, -0.0698);
  EXPECT_DOUBLE_EQ(j4.effort, 87);
  const LinkSpec& l1 = r.links[r.FindLink("panda_link1")];
  EXPECT_DOUBLE_EQ(l1.mass, 4.970684);
  EXPECT_NEAR(l1.inertia_com_L(0, 2), 0.006772, 1e-12);
  const JointSpec& tip = r.joints[r.FindJoint("panda_fingertip_centered_joint")];
  EXPECT_DOUBLE_EQ(tip.X_PJ.p.z(), 0.1034);
  double total = 0;
  for (const auto& l : r.links) total += l.mass;
  EXPECT_NEAR(total,
              0.629769 + 4.970684 + 0.646926 + 3.228604 + 3.587895 + 1.225946 + 1.666555 +
                  0.735522 + 0.73 + 2 * 0.0297 + 1e-6,
              1e-9);
}

TEST(RobotSpec, ReexpressesInertiaIntoLinkAxes) {
  // A rod with its long axis along the COM frame's x, rotated 90 deg about z: in link axes the
  // large moments must move from y,z-about-x to the right axes.
  Eigen::Matrix3d I_C = Eigen::Vector3d(0.001, 0.02, 0.02).asDiagonal();
  Pose X_LC(Eigen::Vector3d(0.1, 0, 0), QuatFromRpy(0, 0, M_PI / 2));
  Eigen::Vector3d com;
  Eigen::Matrix3d I;
  ReexpressInertia(X_LC, I_C, &com, &I);
  EXPECT_NEAR(I(0, 0), 0.02, 1e-12);
  EXPECT_NEAR(I(1, 1), 0.001, 1e-12);
  EXPECT_NEAR(I(2, 2), 0.02, 1e-12);
  EXPECT_NEAR(com.x(), 0.1, 1e-15);
}

TEST(RobotSpec, BadUrdfsNameTheElement) {
  auto fails = [](const std::string& xml, const std::string& pattern) {
    try {
      ParseUrdf(xml, "test.urdf");
      ADD_FAILURE() << "expected an error matching " << pattern;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(pattern), std::string::npos) << e.what();
    }
  };
  fails("<robot", "test.urdf: not a valid URDF");
  fails(Wrap(std::string(kLinkA) +
             "<link name=\"b\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" "
             "ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>"
             "<joint name=\"f\" type=\"floating\"><parent link=\"a\"/><child link=\"b\"/></joint>"),
        "joint 'f': unsupported joint type (got floating");
  fails(Wrap(std::string(kLinkA) + "<link name=\"b\"/>" +
             "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>"
             "<axis xyz=\"0 0 1\"/><limit lower=\"0\" upper=\"1\" effort=\"1\" velocity=\"1\"/>"
             "</joint>"),
        "joint 'j' moves links with no mass");
  fails(Wrap(std::string(kLinkA) +
             "<link name=\"b\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" "
             "ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"5\"/></inertial></link>"
             "<joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>"),
        "link 'b': principal moments violate the triangle inequality");
  fails(Wrap(std::string(kLinkA) +
             "<link name=\"b\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" "
             "ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>"
             "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>"
             "<axis xyz=\"0 0 1\"/><limit lower=\"1\" upper=\"0\" effort=\"1\" velocity=\"1\"/>"
             "</joint>"),
        "joint 'j': limit lower must be below upper");
  try {
    LoadUrdf("/nonexistent/robot.urdf");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("urdf: cannot read '/nonexistent/robot.urdf'"),
              std::string::npos);
  }
}

}  // namespace
}  // namespace iwm::sim
