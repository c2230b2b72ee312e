#include "render/primitives.h"

#include <cmath>
#include <vector>

#include "core/error.h"

namespace iwm::render {
namespace {

struct Builder {
  std::vector<Eigen::Vector3d> v;
  std::vector<Eigen::Vector3i> f;
  int Vertex(const Eigen::Vector3d& p) {
    v.push_back(p);
    return static_cast<int>(v.size()) - 1;
  }
  void Tri(int a, int b, int c) { f.emplace_back(a, b, c); }
  // Quad a-b-c-d counter-clockwise.
  void Quad(int a, int b, int c, int d) {
    Tri(a, b, c);
    Tri(a, c, d);
  }
  // A grid patch origin + s*u + t*w, s,t in [0,1], normal u x w.
  void Patch(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& w,
             int n) {
    const int base = static_cast<int>(v.size());
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) Vertex(origin + u * (double(i) / n) + w * (double(j) / n));
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int a = base + j * (n + 1) + i;
        Quad(a, a + 1, a + n + 2, a + n + 1);
      }
  }
  assets::TriMesh Build(const std::string& name) const {
    assets::TriMesh m;
    m.name = name;
    m.vertices.resize(static_cast<int>(v.size()), 3);
    for (size_t i = 0; i < v.size(); ++i) m.vertices.row(i) = v[i].transpose();
    m.faces.resize(static_cast<int>(f.size()), 3);
    for (size_t i = 0; i < f.size(); ++i) m.faces.row(i) = f[i].transpose();
    return m;
  }
};

void CheckPositive(double x, const char* what, const char* fname) {
  IWM_CHECK(std::isfinite(x) && x > 0, fname, ": ", what, " must be finite and > 0 (got ", x, ")");
}

}  // namespace

assets::TriMesh MakeBox(const Eigen::Vector3d& size, int subdivisions) {
  for (int j = 0; j < 3; ++j) CheckPositive(size(j), "size", "iwm.render.box");
  IWM_CHECK(subdivisions >= 1 && subdivisions <= 256,
            "iwm.render.box: subdivisions must be in 1..256 (got ", subdivisions, ")");
  const Eigen::Vector3d h = size / 2;
  const Eigen::Vector3d X(size.x(), 0, 0), Y(0, size.y(), 0), Z(0, 0, size.z());
  Builder b;
  const int n = subdivisions;
  b.Patch(Eigen::Vector3d(-h.x(), -h.y(), h.z()), X, Y, n);   // +z
  b.Patch(Eigen::Vector3d(-h.x(), -h.y(), -h.z()), Y, X, n);  // -z
  b.Patch(Eigen::Vector3d(h.x(), -h.y(), -h.z()), Y, Z, n);   // +x
  b.Patch(Eigen::Vector3d(-h.x(), -h.y(), -h.z()), Z, Y, n);  // -x
  b.Patch(Eigen::Vector3d(-h.x(), h.y(), -h.z()), Z, X, n);   // +y
  b.Patch(Eigen::Vector3d(-h.x(), -h.y(), -h.z()), X, Z, n);  // -y
  return b.Build("box");
}

assets::TriMesh MakePlane(double size_x, double size_y, int subdivisions) {
  CheckPositive(size_x, "size_x", "iwm.render.plane");
  CheckPositive(size_y, "size_y", "iwm.render.plane");
  IWM_CHECK(subdivisions >= 1 && subdivisions <= 1024,
            "iwm.render.plane: subdivisions must be in 1..1024 (got ", subdivisions, ")");
  Builder b;
  b.Patch(Eigen::Vector3d(-size_x / 2, -size_y / 2, 0), Eigen::Vector3d(size_x, 0, 0),
          Eigen::Vector3d(0, size_y, 0), subdivisions);
  return b.Build("plane");
}

assets::TriMesh MakeCylinder(double radius, double height, int segments) {
  CheckPositive(radius, "radius", "iwm.render.cylinder");
  CheckPositive(height, "height", "iwm.render.cylinder");
  IWM_CHECK(segments >= 3 && segments <= 4096,
            "iwm.render.cylinder: segments must be in 3..4096 (got ", segments, ")");
  Builder b;
  const int top_c = b.Vertex({0, 0, height}), bot_c = b.Vertex({0, 0, 0});
  std::vector<int> top(segments), bot(segments);
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    top[i] = b.Vertex({radius * std::cos(a), radius * std::sin(a), height});
    bot[i] = b.Vertex({radius * std::cos(a), radius * std::sin(a), 0});
  }
  for (int i = 0; i < segments; ++i) {
    const int j = (i + 1) % segments;
    b.Tri(top_c, top[i], top[j]);
    b.Tri(bot_c, bot[j], bot[i]);
    b.Quad(bot[i], bot[j], top[j], top[i]);
  }
  return b.Build("cylinder");
}

assets::TriMesh MakeBlockWithHole(const Eigen::Vector3d& size, double hole_radius,
                                  double hole_depth, int segments) {
  for (int j = 0; j < 3; ++j) CheckPositive(size(j), "size", "iwm.render.block_with_hole");
  CheckPositive(hole_radius, "hole_radius", "iwm.render.block_with_hole");
  CheckPositive(hole_depth, "hole_depth", "iwm.render.block_with_hole");
  IWM_CHECK(2 * hole_radius < std::min(size.x(), size.y()) && hole_depth < size.z(),
            "iwm.render.block_with_hole: the hole (radius ", hole_radius, ", depth ", hole_depth,
            ") must fit inside the block (", size.x(), " x ", size.y(), " x ", size.z(), ")");
  IWM_CHECK(segments >= 4 && segments % 4 == 0 && segments <= 4096,
            "iwm.render.block_with_hole: segments must be a multiple of 4 in 4..4096 (got ",
            segments, ")");
  Builder b;
  const double hx = size.x() / 2, hy = size.y() / 2, top = size.z(), floor = top - hole_depth;
  // The square outline as a ring: the point on the ray of each segment angle, with the
  // four corners inserted where they fall between two rays. Sides, bottom and the top
  // annulus share these vertices, so the block is closed (no T-junctions).
  std::vector<Eigen::Vector2d> outline;
  std::vector<int> ray_at(segments + 1);  // outline index of segment i's ray point
  const double corner_angle[4] = {std::atan2(hy, hx), M_PI - std::atan2(hy, hx),
                                  M_PI + std::atan2(hy, hx), 2 * M_PI - std::atan2(hy, hx)};
  int next_corner = 0;
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    const double c = std::cos(a), s = std::sin(a);
    const double t = std::min(hx / std::max(std::abs(c), 1e-12), hy / std::max(std::abs(s), 1e-12));
    while (next_corner < 4 && corner_angle[next_corner] < a - 1e-12) {
      const double ca = corner_angle[next_corner++];
      outline.emplace_back(std::cos(ca) > 0 ? hx : -hx, std::sin(ca) > 0 ? hy : -hy);
    }
    if (next_corner < 4 && std::abs(corner_angle[next_corner] - a) <= 1e-12) ++next_corner;
    ray_at[i] = static_cast<int>(outline.size());
    outline.emplace_back(t * c, t * s);
  }
  while (next_corner < 4) {
    const double ca = corner_angle[next_corner++];
    outline.emplace_back(std::cos(ca) > 0 ? hx : -hx, std::sin(ca) > 0 ? hy : -hy);
  }
  const int no = static_cast<int>(outline.size());
  ray_at[segments] = no;  // wraps to index 0
  std::vector<int> top_ring(no), bottom_ring(no), rim(segments), low(segments);
  for (int k = 0; k < no; ++k) {
    top_ring[k] = b.Vertex({outline[k].x(), outline[k].y(), top});
    bottom_ring[k] = b.Vertex({outline[k].x(), outline[k].y(), 0});
  }
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    rim[i] = b.Vertex({hole_radius * std::cos(a), hole_radius * std::sin(a), top});
    low[i] = b.Vertex({hole_radius * std::cos(a), hole_radius * std::sin(a), floor});
  }
  const int floor_c = b.Vertex({0, 0, floor}), bottom_c = b.Vertex({0, 0, 0});
  for (int i = 0; i < segments; ++i) {
    const int j = (i + 1) % segments;
    for (int k = ray_at[i]; k < ray_at[i + 1]; ++k)  // top annulus: fan from the rim point
      b.Tri(rim[i], top_ring[k % no], top_ring[(k + 1) % no]);
    b.Tri(rim[i], top_ring[ray_at[i + 1] % no], rim[j]);
    b.Quad(rim[j], low[j], low[i], rim[i]);  // hole wall, normal towards the axis
    b.Tri(floor_c, low[i], low[j]);          // hole floor, normal +z
  }
  for (int k = 0; k < no; ++k) {
    const int l = (k + 1) % no;
    b.Quad(bottom_ring[k], bottom_ring[l], top_ring[l], top_ring[k]);  // sides, outward
    b.Tri(bottom_c, bottom_ring[l], bottom_ring[k]);                   // bottom, normal -z
  }
  return b.Build("block_with_hole");
}

assets::TriMesh Concat(const assets::TriMesh& a, const assets::TriMesh& b) {
  assets::TriMesh m;
  m.name = a.name;
  m.vertices.resize(a.num_vertices() + b.num_vertices(), 3);
  m.vertices << a.vertices, b.vertices;
  m.faces.resize(a.num_faces() + b.num_faces(), 3);
  m.faces.topRows(a.num_faces()) = a.faces;
  m.faces.bottomRows(b.num_faces()) = b.faces.array() + a.num_vertices();
  return m;
}

assets::TriMesh Transformed(const assets::TriMesh& mesh, const Eigen::Matrix3d& R,
                            const Eigen::Vector3d& p) {
  assets::TriMesh m = mesh;
  for (int i = 0; i < m.num_vertices(); ++i)
    m.vertices.row(i) = (R * mesh.vertices.row(i).transpose() + p).transpose();
  return m;
}

}  // namespace iwm::render
