#include "sim/analytic_shapes.h"

#include <cmath>

#include "core/error.h"
#ifdef IWM_SIM_HAVE_RENDER
#include "render/primitives.h"
#endif

namespace iwm::sim {
namespace {

// Signed distance and gradient of a 2-D box |q| <= h (q already folded to the first quadrant).
inline double Box2(double qx, double qy, double hx, double hy, double* gx, double* gy) {
  const double dx = qx - hx, dy = qy - hy;
  if (dx > 0 || dy > 0) {
    const double ox = std::max(dx, 0.0), oy = std::max(dy, 0.0);
    const double n = std::sqrt(ox * ox + oy * oy);
    *gx = ox / n;
    *gy = oy / n;
    return n;
  }
  if (dx > dy) {
    *gx = 1, *gy = 0;
    return dx;
  }
  *gx = 0, *gy = 1;
  return dy;
}

// Finite cylinder along z: radius r, z in [z0, z1].
inline double Cylinder(const Eigen::Vector3d& p, double r, double z0, double z1,
                       Eigen::Vector3d* g) {
  const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y());
  const double zc = 0.5 * (z0 + z1), hz = 0.5 * (z1 - z0);
  const double dz = p.z() - zc;
  double gr, gz;
  const double d = Box2(rho, std::abs(dz), r, hz, &gr, &gz);
  const double cx = rho > 1e-12 ? p.x() / rho : 1.0, cy = rho > 1e-12 ? p.y() / rho : 0.0;
  *g = Eigen::Vector3d(gr * cx, gr * cy, gz * (dz >= 0 ? 1.0 : -1.0));
  return d;
}

// Axis-aligned box centred at c with half sizes h.
inline double Box3(const Eigen::Vector3d& p, const Eigen::Vector3d& c, const Eigen::Vector3d& h,
                   Eigen::Vector3d* g) {
  const Eigen::Vector3d d = p - c;
  const Eigen::Vector3d q = d.cwiseAbs() - h;
  const Eigen::Vector3d s(d.x() >= 0 ? 1 : -1, d.y() >= 0 ? 1 : -1, d.z() >= 0 ? 1 : -1);
  if ((q.array() > 0).any()) {
    const Eigen::Vector3d o = q.cwiseMax(0.0);
    const double n = o.norm();
    *g = (o / n).cwiseProduct(s);
    return n;
  }
  int k;
  const double m = q.maxCoeff(&k);
  *g = Eigen::Vector3d::Zero();
  (*g)(k) = s(k);
  return m;
}

}  // namespace

void SocketWithHoleSdf::Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const {
  const Eigen::Vector3d c(0, 0, 0.5 * s_.socket_height);
  const Eigen::Vector3d h(s_.socket_half_width, s_.socket_half_width, 0.5 * s_.socket_height);
  const double z0 = s_.socket_height - s_.hole_depth, z1 = s_.socket_height + 0.05;
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    const Eigen::Vector3d x = p.row(i).transpose();
    Eigen::Vector3d gb, gh;
    const double db = Box3(x, c, h, &gb);
    const double dh = -Cylinder(x, s_.hole_radius, z0, z1, &gh);  // outside of the hole
    if (db >= dh) {
      (*dist)(i) = db;
      grad->row(i) = gb.transpose();
    } else {
      (*dist)(i) = dh;
      grad->row(i) = -gh.transpose();
    }
  }
}

void CylinderSdf::Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const {
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    Eigen::Vector3d g;
    (*dist)(i) = Cylinder(p.row(i).transpose(), r_, z0_, z1_, &g);
    grad->row(i) = g.transpose();
  }
}

std::shared_ptr<ContactAssembly> MakeAnalyticRoundPeg(const RoundPegSpec& s,
                                                      const std::string& id) {
  IWM_CHECK(s.clearance >= 0 && s.clearance < s.hole_radius,
            "sim.analytic_peg: clearance must be in [0, hole_radius) (got ", s.clearance, ")");
  IWM_CHECK(s.hole_depth > 0 && s.hole_depth < s.socket_height,
            "sim.analytic_peg: hole_depth must be in (0, socket_height)");
  IWM_CHECK(s.point_pitch > 1e-4, "sim.analytic_peg: point_pitch too small");
  // Bounded before anything is allocated: the hole must fit in the block, and the plug's
  // sample points (a disc of rings plus rings up the side) must stay a contact-sized set.
  IWM_CHECK(s.hole_radius > 0 && s.hole_radius < s.socket_half_width,
            "sim.analytic_peg: hole_radius must be in (0, socket_half_width = ",
            s.socket_half_width, ") (got ", s.hole_radius, ")");
  IWM_CHECK(s.socket_half_width <= 0.5 && s.socket_height <= 0.5 && s.plug_length > 0 &&
                s.plug_length <= 0.5,
            "sim.analytic_peg: socket_half_width, socket_height and plug_length must be at most "
            "0.5 m (and plug_length > 0)");
  {
    const double rr = s.hole_radius - s.clearance, pitch = s.point_pitch;
    const double points = M_PI * rr * rr / (pitch * pitch) +
                          (2 * M_PI * rr / pitch + 1) * (s.plug_length / pitch + 1);
    constexpr double kMaxPoints = 200000;
    IWM_CHECK(points <= kMaxPoints, "sim.analytic_peg: about ", static_cast<int64_t>(points),
              " plug sample points (hole_radius ", s.hole_radius, ", plug_length ", s.plug_length,
              ", point_pitch ", s.point_pitch, "); at most ", static_cast<int64_t>(kMaxPoints),
              ": raise point_pitch");
  }
  auto a = std::make_shared<ContactAssembly>();
  a->id = id;
  const double r = s.hole_radius - s.clearance;
  const double z0 = s.socket_height - s.hole_depth, z1 = z0 + s.plug_length;
  std::vector<Eigen::Vector3d> pts;
  // Bottom face (rings), the bottom edge, then rings up the side.
  for (double rr = 0; rr < r - 0.25 * s.point_pitch; rr += s.point_pitch) {
    const int n = rr == 0 ? 1 : static_cast<int>(std::ceil(2 * M_PI * rr / s.point_pitch));
    for (int k = 0; k < n; ++k) {
      const double t = 2 * M_PI * k / n;
      pts.emplace_back(rr * std::cos(t), rr * std::sin(t), z0);
    }
  }
  const int ring = static_cast<int>(std::ceil(2 * M_PI * r / s.point_pitch));
  for (double z = z0; z <= z1 + 1e-12; z += s.point_pitch)
    for (int k = 0; k < ring; ++k) {
      const double t =
          2 * M_PI * (k + 0.5 * (static_cast<int>((z - z0) / s.point_pitch) % 2)) / ring;
      pts.emplace_back(r * std::cos(t), r * std::sin(t), z);
    }
  a->plug_points.resize(static_cast<Eigen::Index>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) a->plug_points.row(i) = pts[i].transpose();
  a->socket_sdf = std::make_shared<SocketWithHoleSdf>(s);
  a->plug_sdf = std::make_shared<CylinderSdf>(r, z0, z1);
  a->disassembly_dist = s.hole_depth;
  a->plug_mass = s.density * M_PI * r * r * s.plug_length;
  a->plug_com = Eigen::Vector3d(0, 0, 0.5 * (z0 + z1));
  const double m = a->plug_mass, L = s.plug_length;
  a->plug_inertia =
      Eigen::Vector3d(m * (3 * r * r + L * L) / 12, m * (3 * r * r + L * L) / 12, m * r * r / 2)
          .asDiagonal();
  a->plug_width = 2 * r;
  a->socket_top = s.socket_height;
#ifdef IWM_SIM_HAVE_RENDER
  // Visual meshes for the depth camera, from the render layer's primitives.
  a->plug_mesh = std::make_shared<const assets::TriMesh>(
      render::Transformed(render::MakeCylinder(r, s.plug_length, 32), Eigen::Matrix3d::Identity(),
                          Eigen::Vector3d(0, 0, z0)));
  a->socket_mesh = std::make_shared<const assets::TriMesh>(render::MakeBlockWithHole(
      Eigen::Vector3d(2 * s.socket_half_width, 2 * s.socket_half_width, s.socket_height),
      s.hole_radius, s.hole_depth, 48));
#endif
  a->socket_box_min = Eigen::Vector3d(-s.socket_half_width, -s.socket_half_width, 0);
  a->socket_box_max = Eigen::Vector3d(s.socket_half_width, s.socket_half_width, s.socket_height);
  // Grasp: hand z pointing down, fingertip centre grasp_depth below the plug top; the hand
  // origin sits 0.1034 m above the fingertip centre (Franka).
  const Eigen::Vector3d tip(0, 0, z1 - s.grasp_depth);
  a->X_plug_hand = Pose(tip + Eigen::Vector3d(0, 0, 0.1034),
                        Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())));
  return a;
}

}  // namespace iwm::sim
