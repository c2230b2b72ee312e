#include "sim/asset_adapter.h"

#include <cmath>

#include "assets/mesh_props.h"
#include "assets/sampling.h"
#include "core/error.h"
#include "core/rng.h"

namespace iwm::sim {
namespace {

class AssetsSdf : public SdfField {
 public:
  explicit AssetsSdf(std::shared_ptr<const assets::Sdf> sdf) : sdf_(std::move(sdf)) {}
  void Query(const Points3& p, Eigen::VectorXd* dist, Points3* grad) const override {
    sdf_->Query(p.data(), p.rows(), dist->data(), grad->data());
  }

 private:
  std::shared_ptr<const assets::Sdf> sdf_;
};

}  // namespace

std::shared_ptr<const ContactAssembly> FromAssetsAssembly(assets::Assembly& a,
                                                          const AdapterOptions& o) {
  const std::string who = "iwm.sim.assembly: assembly '" + a.id + "'";
  IWM_CHECK(a.plug && a.socket, who, ": has no plug or socket mesh");
  IWM_CHECK(o.surface_points >= 10 && o.surface_points <= 100000, who,
            ": points must be in 10..100000 (got ", o.surface_points, ")");
  if (!a.plug_sdf || !a.socket_sdf) assets::BuildSdfs(a, {}, assets::DefaultCacheDir());
  auto out = std::make_shared<ContactAssembly>();
  out->id = a.id;
  Rng rng(o.seed);
  assets::SurfaceSamples s = assets::SampleSurface(*a.plug, o.surface_points, rng);
  if (o.edge_spacing > 0) s = assets::Concat(s, assets::SampleSharpEdges(*a.plug, o.edge_spacing));
  out->plug_points = s.points;
  out->socket_sdf = std::make_shared<AssetsSdf>(a.socket_sdf);
  out->plug_sdf = std::make_shared<AssetsSdf>(a.plug_sdf);
  out->X_plug_hand = a.grasp;
  out->disassembly_dist =
      a.disassembly_dist_m > 0 ? a.disassembly_dist_m : a.geometric_disassembly_m;
  const assets::MassProperties mp = assets::ComputeMassProperties(*a.plug, a.plug_density);
  IWM_CHECK(mp.mass > 0, who, ": plug mass is not positive (got ", mp.mass,
            " kg; is the mesh inside out?)");
  out->plug_mass = mp.mass;
  out->plug_com = mp.com;
  out->plug_inertia = mp.inertia_com;
  // Finger opening: the plug's extent along the hand's y axis (the fingers close along it).
  const Eigen::Matrix3d R_HP = a.grasp.q.toRotationMatrix().transpose();
  double lo = 1e30, hi = -1e30;
  for (int i = 0; i < a.plug->num_vertices(); ++i) {
    const double y = (R_HP * (a.plug->vertices.row(i).transpose() - a.grasp.p)).y();
    lo = std::min(lo, y);
    hi = std::max(hi, y);
  }
  out->plug_width = hi - lo;
  const assets::Aabb box = assets::BoundingBox(*a.socket);
  out->socket_box_min = box.lo;
  out->socket_box_max = box.hi;
  out->socket_top = box.hi.z();
  out->plug_mesh = a.plug;
  out->socket_mesh = a.socket;
  out->Check();
  return out;
}

}  // namespace iwm::sim
