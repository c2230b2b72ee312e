// Analytic shapes with exact signed distance fields, for validating the contact model against
// ground truth and for fast tests: a round peg (cylinder) and its socket (a box with a
// cylindrical blind hole). MakeAnalyticRoundPeg builds a full ContactAssembly in AutoMate's
// convention (socket base at z = 0, plug at its assembled pose, grasp from above).
// The assets layer's generator is the project's assembly source; this is a reference.
// Thread-safe (immutable). Units: metres.
#pragma once

#include <memory>

#include "sim/geometry.h"

namespace iwm::sim {

struct RoundPegSpec {
  double hole_radius = 0.006;    // m
  double clearance = 0.0005;     // radial, m (plug radius = hole_radius - clearance)
  double hole_depth = 0.020;     // m
  double socket_height = 0.030;  // m (socket block, base at z = 0)
  double socket_half_width = 0.02;
  double plug_length = 0.040;   // m
  double point_pitch = 0.0015;  // m between plug sample points
  double density = 8000;        // kg/m^3
  double grasp_depth = 0.010;   // fingertip centre this far below the plug top (m)
};

// SDF of a box minus a blind cylindrical hole from its top face (socket frame).
class SocketWithHoleSdf : public SdfField {
 public:
  explicit SocketWithHoleSdf(const RoundPegSpec& s) : s_(s) {}
  void Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const override;

 private:
  RoundPegSpec s_;
};

// SDF of a solid cylinder along z from z0 to z1 (plug frame).
class CylinderSdf : public SdfField {
 public:
  CylinderSdf(double radius, double z0, double z1) : r_(radius), z0_(z0), z1_(z1) {}
  void Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const override;

 private:
  double r_, z0_, z1_;
};

std::shared_ptr<ContactAssembly> MakeAnalyticRoundPeg(const RoundPegSpec& spec,
                                                      const std::string& id = "analytic_peg");

}  // namespace iwm::sim
