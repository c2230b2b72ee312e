#include "render/decimate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#include "core/error.h"

namespace iwm::render {
namespace {

using Key = std::array<int64_t, 3>;

// Groups vertices by key (deterministically: sorted by key, then index) and returns the
// group of each vertex and the number of groups.
template <class KeyFn>
int GroupVertices(int n, KeyFn key_of, std::vector<int>* group) {
  std::vector<Key> keys(n);
  for (int i = 0; i < n; ++i) keys[i] = key_of(i);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return keys[a] < keys[b]; });
  group->assign(n, -1);
  int groups = 0;
  for (int k = 0; k < n; ++k) {
    if (k > 0 && keys[order[k]] != keys[order[k - 1]]) ++groups;
    (*group)[order[k]] = groups;
  }
  return n > 0 ? groups + 1 : 0;
}

// Rebuilds a mesh whose vertex i moves to group[i] at position pos[group]; drops
// degenerate and duplicate faces (same vertex set, whatever the order).
assets::TriMesh Remap(const assets::TriMesh& mesh, const std::vector<int>& group,
                      const assets::Vertices& pos, const std::string& name) {
  const int nf = mesh.num_faces();
  std::vector<std::array<int, 3>> faces;
  faces.reserve(nf);
  std::vector<std::array<int, 4>> sorted;  // sorted triple + face slot, to find duplicates
  sorted.reserve(nf);
  for (int f = 0; f < nf; ++f) {
    const int a = group[mesh.faces(f, 0)], b = group[mesh.faces(f, 1)], c = group[mesh.faces(f, 2)];
    if (a == b || b == c || a == c) continue;
    std::array<int, 3> s = {a, b, c};
    std::sort(s.begin(), s.end());
    sorted.push_back({s[0], s[1], s[2], static_cast<int>(faces.size())});
    faces.push_back({a, b, c});
  }
  std::sort(sorted.begin(), sorted.end());
  std::vector<char> keep(faces.size(), 1);
  for (size_t k = 1; k < sorted.size(); ++k) {
    if (sorted[k][0] == sorted[k - 1][0] && sorted[k][1] == sorted[k - 1][1] &&
        sorted[k][2] == sorted[k - 1][2])
      keep[sorted[k][3]] = 0;
  }
  // Compact the vertices that are still used, in order of first use.
  std::vector<int> new_index(pos.rows(), -1);
  int nv = 0, kept = 0;
  for (size_t f = 0; f < faces.size(); ++f) {
    if (!keep[f]) continue;
    ++kept;
    for (int v : faces[f])
      if (new_index[v] < 0) new_index[v] = nv++;
  }
  assets::TriMesh out;
  out.name = name;
  out.vertices.resize(nv, 3);
  out.faces.resize(kept, 3);
  for (int v = 0; v < pos.rows(); ++v)
    if (new_index[v] >= 0) out.vertices.row(new_index[v]) = pos.row(v);
  int r = 0;
  for (size_t f = 0; f < faces.size(); ++f) {
    if (!keep[f]) continue;
    for (int j = 0; j < 3; ++j) out.faces(r, j) = new_index[faces[f][j]];
    ++r;
  }
  return out;
}

double Diagonal(const assets::TriMesh& mesh) {
  if (mesh.num_vertices() == 0) return 0.0;
  return (mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff()).norm();
}

}  // namespace

assets::TriMesh Weld(const assets::TriMesh& mesh) {
  const int n = mesh.num_vertices();
  std::vector<int> group;
  const int groups = GroupVertices(
      n,
      [&](int i) {
        // Bit patterns of the coordinates: exact equality, no tolerance.
        Key k;
        for (int j = 0; j < 3; ++j) {
          const double x = mesh.vertices(i, j) == 0.0 ? 0.0 : mesh.vertices(i, j);  // -0 == 0
          int64_t bits;
          static_assert(sizeof(bits) == sizeof(x));
          std::memcpy(&bits, &x, sizeof(x));
          k[j] = bits;
        }
        return k;
      },
      &group);
  assets::Vertices pos(groups, 3);
  for (int i = 0; i < n; ++i) pos.row(group[i]) = mesh.vertices.row(i);
  return Remap(mesh, group, pos, mesh.name);
}

assets::TriMesh ClusterVertices(const assets::TriMesh& mesh, double cell_m) {
  IWM_CHECK(cell_m > 0 && std::isfinite(cell_m),
            "iwm.render.decimate: cell size must be finite and > 0 (got ", cell_m, ")");
  const int n = mesh.num_vertices();
  if (n == 0) return mesh;
  const Eigen::RowVector3d lo = mesh.vertices.colwise().minCoeff();
  std::vector<int> group;
  const int groups = GroupVertices(
      n,
      [&](int i) {
        Key k;
        for (int j = 0; j < 3; ++j)
          k[j] = static_cast<int64_t>(std::floor((mesh.vertices(i, j) - lo(j)) / cell_m));
        return k;
      },
      &group);
  // Representative: the mean of the cluster's vertices.
  assets::Vertices pos = assets::Vertices::Zero(groups, 3);
  std::vector<int> count(groups, 0);
  for (int i = 0; i < n; ++i) {
    pos.row(group[i]) += mesh.vertices.row(i);
    ++count[group[i]];
  }
  for (int g = 0; g < groups; ++g) pos.row(g) /= count[g];
  return Remap(mesh, group, pos, mesh.name);
}

assets::TriMesh Decimate(const assets::TriMesh& mesh, int max_triangles) {
  IWM_CHECK(max_triangles >= 4, "iwm.render.decimate: max_triangles must be >= 4 (got ",
            max_triangles, ")");
  if (mesh.num_faces() <= max_triangles) return mesh;
  const std::string suffix = " (decimated " + std::to_string(mesh.num_faces()) + "->";
  const double diag = Diagonal(mesh);
  assets::TriMesh best;
  bool have_best = false;
  if (diag > 0) {
    // Bisection on log(cell): the face count falls (roughly monotonically) as cells grow.
    double lo = std::log(diag * 1e-5), hi = std::log(diag);
    for (int it = 0; it < 24; ++it) {
      const double mid = 0.5 * (lo + hi);
      assets::TriMesh m = ClusterVertices(mesh, std::exp(mid));
      if (m.num_faces() <= max_triangles) {
        if (!have_best || m.num_faces() > best.num_faces()) {
          best = std::move(m);
          have_best = true;
        }
        hi = mid;
      } else {
        lo = mid;
      }
      if (have_best && best.num_faces() >= 0.95 * max_triangles) break;
    }
  }
  if (!have_best) {  // degenerate (zero-size) mesh: everything collapses
    best = ClusterVertices(mesh, std::max(diag, 1e-9));
  }
  best.name = mesh.name + suffix + std::to_string(best.num_faces()) + ")";
  return best;
}

}  // namespace iwm::render
