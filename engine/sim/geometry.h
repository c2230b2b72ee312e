// What the simulator needs to know about one assembly, independent of where it came from
// (the assets layer's generator or the AutoMate loader; sim/asset_adapter.h converts).
// - SdfField: a signed distance field queried in batches: distance (negative inside) and its
//   gradient at n points, all in the field's own frame (the socket or plug frame). Must be
//   safe to call from several threads at once (read-only).
// - ContactAssembly: plug sample points, socket and plug SDFs, grasp, disassembly distance,
//   plug mass properties. Plug and socket share the assembled frame: the plug's goal pose is
//   the socket pose. Immutable once built; shared by every env that uses it.
// Units: metres, kilograms.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "assets/mesh.h"
#include "core/pose.h"

namespace iwm::sim {

using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

class SdfField {
 public:
  virtual ~SdfField() = default;
  // dist[i] = signed distance of p.row(i); grad.row(i) = its gradient (unit length where the
  // field is a distance). n = p.rows(); dist and grad are sized by the caller.
  virtual void Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const = 0;
};

struct ContactAssembly {
  std::string id;
  Points3 plug_points;  // surface samples in the plug frame (contact and rewards)
  std::shared_ptr<const SdfField> socket_sdf;  // socket frame
  std::shared_ptr<const SdfField> plug_sdf;    // plug frame (distance reward)
  Pose X_plug_hand;             // the hand (palm) frame in the plug frame when grasped
  double disassembly_dist = 0;  // lift at which plug and socket separate (m)
  double plug_mass = 0;         // kg
  Eigen::Vector3d plug_com = Eigen::Vector3d::Zero();                 // plug frame
  Eigen::Matrix3d plug_inertia = Eigen::Matrix3d::Identity() * 1e-6;  // about the COM
  double plug_width = 0.02;  // across the fingers (m), for the finger opening
  double socket_top = 0.0;   // height of the socket's top face in its frame (m)
  // The socket's bounding box (socket frame): plug points outside it (plus the contact margin)
  // cannot touch the socket, so the contact force skips their SDF query.
  Eigen::Vector3d socket_box_min = Eigen::Vector3d::Constant(-1e30);
  Eigen::Vector3d socket_box_max = Eigen::Vector3d::Constant(1e30);

  // Visual meshes for the depth camera (assembly frame; may be null: nothing drawn).
  std::shared_ptr<const assets::TriMesh> plug_mesh, socket_mesh;

  void Check() const;  // throws iwm::Error naming what is missing or wrong
};

}  // namespace iwm::sim
