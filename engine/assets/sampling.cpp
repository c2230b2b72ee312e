#include "assets/sampling.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "core/error.h"

namespace iwm::assets {
namespace {
using Eigen::Vector3d;
Vector3d Vtx(const TriMesh& m, int i) { return m.vertices.row(i).transpose(); }
Vector3d FaceNormal(const TriMesh& m, int f, double* area) {
  const Vector3d a = Vtx(m, m.faces(f, 0)), b = Vtx(m, m.faces(f, 1)), c = Vtx(m, m.faces(f, 2));
  const Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  if (area) *area = 0.5 * len;
  return len > 0 ? Vector3d(n / len) : Vector3d::Zero();
}
}  // namespace

SurfaceSamples SampleSurface(const TriMesh& mesh, int n, Rng& rng) {
  IWM_CHECK(n >= 1, "assets.sample_surface: count must be >= 1 (got ", n, ")");
  const int nf = mesh.num_faces();
  std::vector<double> cdf(nf);
  double total = 0;
  for (int f = 0; f < nf; ++f) {
    double area;
    FaceNormal(mesh, f, &area);
    total += area;
    cdf[f] = total;
  }
  IWM_CHECK(nf > 0 && total > 0, "assets.sample_surface: mesh '", mesh.name,
            "' has no surface area");
  const int m = 6 * n;
  Points cand(m, 3);
  std::vector<int> cand_face(m);
  for (int i = 0; i < m; ++i) {
    const double u = rng.Uniform() * total;
    int f = static_cast<int>(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin());
    f = std::min(f, nf - 1);
    double r1 = rng.Uniform(), r2 = rng.Uniform();
    if (r1 + r2 > 1) {
      r1 = 1 - r1;
      r2 = 1 - r2;
    }
    const Vector3d a = Vtx(mesh, mesh.faces(f, 0)), b = Vtx(mesh, mesh.faces(f, 1)),
                   c = Vtx(mesh, mesh.faces(f, 2));
    cand.row(i) = (a + r1 * (b - a) + r2 * (c - a)).transpose();
    cand_face[i] = f;
  }
  // Farthest-point selection from the first candidate.
  std::vector<double> d2(m, 1e300);
  SurfaceSamples s;
  s.points.resize(n, 3);
  s.normals.resize(n, 3);
  s.faces.resize(n);
  int pick = 0;
  for (int k = 0; k < n; ++k) {
    s.points.row(k) = cand.row(pick);
    s.faces[k] = cand_face[pick];
    s.normals.row(k) = FaceNormal(mesh, cand_face[pick], nullptr).transpose();
    const double px = cand(pick, 0), py = cand(pick, 1), pz = cand(pick, 2);
    int next = 0;
    double best = -1;
    for (int i = 0; i < m; ++i) {
      const double dx = cand(i, 0) - px, dy = cand(i, 1) - py, dz = cand(i, 2) - pz;
      const double e = dx * dx + dy * dy + dz * dz;
      if (e < d2[i]) d2[i] = e;
      if (d2[i] > best) {
        best = d2[i];
        next = i;
      }
    }
    pick = next;
  }
  return s;
}

SurfaceSamples SampleSharpEdges(const TriMesh& mesh, double spacing_m, double min_angle_deg) {
  IWM_CHECK(std::isfinite(spacing_m) && spacing_m > 0,
            "assets.sample_edges: spacing must be > 0 (got ", spacing_m, ")");
  std::map<std::pair<int, int>, std::vector<int>> edges;
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int e = 0; e < 3; ++e) {
      const int a = mesh.faces(f, e), b = mesh.faces(f, (e + 1) % 3);
      edges[{std::min(a, b), std::max(a, b)}].push_back(f);
    }
  const double cos_min = std::cos(min_angle_deg * 3.14159265358979323846 / 180.0);
  std::vector<Vector3d> pts, nrm;
  std::vector<int> fcs;
  std::map<int, std::pair<Vector3d, int>> corner;  // vertex -> summed normal, a face
  for (const auto& [key, fs] : edges) {
    const Vector3d n0 = FaceNormal(mesh, fs[0], nullptr);
    bool sharp = fs.size() != 2;
    Vector3d n = n0;
    if (fs.size() == 2) {
      const Vector3d n1 = FaceNormal(mesh, fs[1], nullptr);
      sharp = n0.dot(n1) < cos_min;
      n = n0 + n1;
    }
    if (!sharp) continue;
    if (n.norm() > 0) n.normalize();
    const Vector3d a = Vtx(mesh, key.first), b = Vtx(mesh, key.second);
    const int k = std::max(1, static_cast<int>(std::floor((b - a).norm() / spacing_m)));
    for (int i = 0; i < k; ++i) {  // interior points at the midpoints of k equal pieces
      pts.push_back(a + (b - a) * ((i + 0.5) / k));
      nrm.push_back(n);
      fcs.push_back(fs[0]);
    }
    for (int v : {key.first, key.second}) {
      auto it = corner.find(v);
      if (it == corner.end())
        it = corner.emplace(v, std::make_pair(Vector3d::Zero().eval(), 0)).first;
      auto& c = it->second;
      c.first += n;
      c.second = fs[0] + 1;
    }
  }
  for (const auto& [v, c] : corner) {
    pts.push_back(Vtx(mesh, v));
    nrm.push_back(c.first.norm() > 0 ? Vector3d(c.first.normalized()) : Vector3d::UnitZ());
    fcs.push_back(c.second - 1);
  }
  SurfaceSamples s;
  s.points.resize(pts.size(), 3);
  s.normals.resize(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) {
    s.points.row(i) = pts[i].transpose();
    s.normals.row(i) = nrm[i].transpose();
  }
  s.faces = std::move(fcs);
  return s;
}

SurfaceSamples Concat(const SurfaceSamples& a, const SurfaceSamples& b) {
  SurfaceSamples s;
  s.points.resize(a.num() + b.num(), 3);
  s.normals.resize(a.num() + b.num(), 3);
  if (a.num()) {
    s.points.topRows(a.num()) = a.points;
    s.normals.topRows(a.num()) = a.normals;
  }
  if (b.num()) {
    s.points.bottomRows(b.num()) = b.points;
    s.normals.bottomRows(b.num()) = b.normals;
  }
  s.faces = a.faces;
  s.faces.insert(s.faces.end(), b.faces.begin(), b.faces.end());
  return s;
}

}  // namespace iwm::assets
