#include "assets/mesh_validate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <queue>
#include <sstream>

#include "assets/mesh_props.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;

void Add(std::vector<MeshIssue>& list, const std::string& name, const std::string& code, int count,
         const std::string& what, bool repaired) {
  std::ostringstream os;
  os << "mesh '" << name << "': " << what;
  if (repaired) os << " (repaired)";
  list.push_back(MeshIssue{code, os.str(), count, repaired});
}

std::string Plural(int n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

// Merges vertices that fall in the same merge_tol cell; returns the number merged.
int MergeClose(TriMesh& m, double tol) {
  std::map<std::array<int64_t, 3>, int> cell;
  std::vector<int> remap(m.num_vertices());
  std::vector<int> keep;
  for (int i = 0; i < m.num_vertices(); ++i) {
    std::array<int64_t, 3> key;
    for (int c = 0; c < 3; ++c) key[c] = static_cast<int64_t>(std::llround(m.vertices(i, c) / tol));
    auto [it, inserted] = cell.emplace(key, static_cast<int>(keep.size()));
    if (inserted) keep.push_back(i);
    remap[i] = it->second;
  }
  const int merged = m.num_vertices() - static_cast<int>(keep.size());
  if (merged == 0) return 0;
  Vertices v(keep.size(), 3);
  for (size_t i = 0; i < keep.size(); ++i) v.row(i) = m.vertices.row(keep[i]);
  m.vertices = std::move(v);
  for (int f = 0; f < m.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) m.faces(f, c) = remap[m.faces(f, c)];
  return merged;
}

void KeepFaces(TriMesh& m, const std::vector<char>& keep) {
  const int n = static_cast<int>(std::count(keep.begin(), keep.end(), 1));
  Faces f(n, 3);
  int k = 0;
  for (int i = 0; i < m.num_faces(); ++i)
    if (keep[i]) f.row(k++) = m.faces.row(i);
  m.faces = std::move(f);
}

void DropUnused(TriMesh& m) {
  std::vector<int> remap(m.num_vertices(), -1);
  int n = 0;
  for (int f = 0; f < m.num_faces(); ++f)
    for (int c = 0; c < 3; ++c)
      if (remap[m.faces(f, c)] < 0) remap[m.faces(f, c)] = n++;
  if (n == m.num_vertices()) {
    bool identity = true;
    for (int i = 0; i < n; ++i) identity &= remap[i] == i;
    if (identity) return;
  }
  Vertices v(n, 3);
  for (int i = 0; i < m.num_vertices(); ++i)
    if (remap[i] >= 0) v.row(remap[i]) = m.vertices.row(i);
  m.vertices = std::move(v);
  for (int f = 0; f < m.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) m.faces(f, c) = remap[m.faces(f, c)];
}

// Drops faces with a repeated vertex, and zero-area slivers (three distinct collinear
// vertices). A sliver's long edge u-v carries its middle vertex w; the one other face on u-v
// is split at w first, so no T-junction (and no hole) is left behind. Returns the count.
int RepairDegenerate(TriMesh& m) {
  int dropped = 0;
  for (int pass = 0; pass < 8; ++pass) {
    std::vector<std::array<int, 3>> faces(m.num_faces());
    for (int f = 0; f < m.num_faces(); ++f)
      faces[f] = {m.faces(f, 0), m.faces(f, 1), m.faces(f, 2)};
    std::multimap<std::pair<int, int>, int> edge_faces;
    for (int f = 0; f < static_cast<int>(faces.size()); ++f)
      for (int e = 0; e < 3; ++e) {
        const int a = faces[f][e], b = faces[f][(e + 1) % 3];
        edge_faces.emplace(std::make_pair(std::min(a, b), std::max(a, b)), f);
      }
    std::vector<char> dead(faces.size(), 0), touched(faces.size(), 0);
    std::vector<std::array<int, 3>> added;
    bool changed = false;
    for (int f = 0; f < static_cast<int>(faces.size()); ++f) {
      const auto t = faces[f];
      if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) {
        dead[f] = 1;
        ++dropped;
        changed = true;
        continue;
      }
      const Vector3d p[3] = {m.vertices.row(t[0]), m.vertices.row(t[1]), m.vertices.row(t[2])};
      const double len =
          std::max({(p[1] - p[0]).norm(), (p[2] - p[1]).norm(), (p[0] - p[2]).norm()});
      if ((p[1] - p[0]).cross(p[2] - p[0]).norm() > 1e-12 * len * len) continue;
      if (touched[f]) continue;  // its neighbourhood changed this pass: next pass
      // Longest edge (u, v) and the middle vertex w.
      int e = 0;
      double best = -1;
      for (int k = 0; k < 3; ++k) {
        const double l = (p[(k + 1) % 3] - p[k]).norm();
        if (l > best) {
          best = l;
          e = k;
        }
      }
      const int u = t[e], v = t[(e + 1) % 3], w = t[(e + 2) % 3];
      int other = -1, n_other = 0;
      auto range = edge_faces.equal_range({std::min(u, v), std::max(u, v)});
      for (auto it = range.first; it != range.second; ++it)
        if (it->second != f && !dead[it->second]) {
          other = it->second;
          ++n_other;
        }
      if (n_other != 1 || touched[other]) continue;  // cannot split safely (now): keep the sliver
      // other runs v -> u (opposite to the sliver) with third vertex x: split it at w.
      auto g = faces[other];
      int k = 0;
      while (k < 3 && !(g[k] == v && g[(k + 1) % 3] == u)) ++k;
      if (k == 3) {  // same direction (inconsistent orientation): split keeping its order
        k = 0;
        while (k < 3 && !(g[k] == u && g[(k + 1) % 3] == v)) ++k;
        if (k == 3) continue;
      }
      const int a = g[k], b = g[(k + 1) % 3], x = g[(k + 2) % 3];
      if (x == w) continue;
      dead[f] = 1;
      ++dropped;
      changed = true;
      dead[other] = 1;
      touched[other] = 1;
      touched[f] = 1;
      added.push_back({a, w, x});
      added.push_back({w, b, x});
    }
    if (!changed) break;
    std::vector<std::array<int, 3>> next;
    for (size_t f = 0; f < faces.size(); ++f)
      if (!dead[f]) next.push_back(faces[f]);
    next.insert(next.end(), added.begin(), added.end());
    m.faces.resize(next.size(), 3);
    for (size_t f = 0; f < next.size(); ++f) m.faces.row(f) << next[f][0], next[f][1], next[f][2];
  }
  DropUnused(m);
  return dropped;
}

struct EdgeUse {
  int face;
  bool forward;  // the face runs min -> max
};

}  // namespace

bool ValidationReport::Has(const std::string& code) const {
  for (const auto* list : {&errors, &warnings})
    for (const MeshIssue& i : *list)
      if (i.code == code) return true;
  return false;
}

std::string ValidationReport::Summary() const {
  std::ostringstream os;
  for (const MeshIssue& i : errors) os << "error: " << i.message << "\n";
  for (const MeshIssue& i : warnings) os << "warning: " << i.message << "\n";
  std::string s = os.str();
  if (s.empty()) s = "mesh '" + name + "': ok\n";
  return s;
}

ValidationReport ValidateMesh(TriMesh& m, const ValidateOptions& opt) {
  ValidationReport r;
  r.name = m.name.empty() ? std::string("<unnamed>") : m.name;
  const std::string& name = r.name;
  if (m.num_vertices() == 0 || m.num_faces() == 0) {
    Add(r.errors, name, "empty", 0,
        "is empty (" + Plural(m.num_vertices(), "vertex", "vertices") + ", " +
            Plural(m.num_faces(), "face", "faces") + ")",
        false);
    return r;
  }
  int bad = 0;
  for (int i = 0; i < m.num_vertices(); ++i)
    if (!m.vertices.row(i).allFinite()) ++bad;
  if (bad) {
    Add(r.errors, name, "non_finite", bad,
        Plural(bad, "vertex is", "vertices are") + " NaN or infinite", false);
    return r;
  }
  bad = 0;
  for (int f = 0; f < m.num_faces(); ++f)
    for (int c = 0; c < 3; ++c)
      if (m.faces(f, c) < 0 || m.faces(f, c) >= m.num_vertices()) ++bad;
  if (bad) {
    Add(r.errors, name, "bad_index", bad,
        Plural(bad, "face index is", "face indices are") + " out of range (expected 0.." +
            std::to_string(m.num_vertices() - 1) + ")",
        false);
    return r;
  }
  const double size = BoundingBox(m).size().maxCoeff();
  if (size > opt.max_size_m || size < opt.min_size_m) {
    std::ostringstream os;
    os << "has an absurd size (bounding box " << size << " m along its longest side, expected "
       << opt.min_size_m << " to " << opt.max_size_m << " m; wrong units?)";
    Add(r.errors, name, "absurd_size", 1, os.str(), false);
    return r;
  }

  TriMesh work = m;  // repairs happen on work; copied back when opt.repair
  r.merged_vertices = MergeClose(work, opt.merge_tol_m);
  if (r.merged_vertices)
    Add(r.warnings, name, "duplicate_vertices", r.merged_vertices,
        Plural(r.merged_vertices, "duplicate vertex", "duplicate vertices") + " merged",
        opt.repair);

  r.degenerate_faces = RepairDegenerate(work);
  {  // duplicate faces
    std::vector<char> keep(work.num_faces(), 1);
    std::map<std::array<int, 3>, int> seen;
    for (int f = 0; f < work.num_faces(); ++f) {
      std::array<int, 3> key{work.faces(f, 0), work.faces(f, 1), work.faces(f, 2)};
      std::sort(key.begin(), key.end());
      if (!seen.emplace(key, f).second) {
        keep[f] = 0;
        ++r.duplicate_faces;
      }
    }
    KeepFaces(work, keep);
    DropUnused(work);
  }
  if (r.degenerate_faces)
    Add(r.warnings, name, "degenerate_faces", r.degenerate_faces,
        Plural(r.degenerate_faces, "degenerate face", "degenerate faces") +
            " dropped (slivers first split their neighbour so the surface stays closed)",
        opt.repair);
  if (r.duplicate_faces)
    Add(r.warnings, name, "duplicate_faces", r.duplicate_faces,
        Plural(r.duplicate_faces, "duplicate face", "duplicate faces") + " dropped", opt.repair);
  if (work.num_faces() == 0) {
    Add(r.errors, name, "empty", 0, "has no valid faces left after dropping degenerate ones",
        false);
    return r;
  }

  // Edges.
  std::map<std::pair<int, int>, std::vector<EdgeUse>> edges;
  for (int f = 0; f < work.num_faces(); ++f)
    for (int e = 0; e < 3; ++e) {
      const int a = work.faces(f, e), b = work.faces(f, (e + 1) % 3);
      edges[{std::min(a, b), std::max(a, b)}].push_back({f, a < b});
    }
  std::vector<std::vector<std::pair<int, bool>>> nbr(
      work.num_faces());  // neighbour, same direction
  for (const auto& [key, uses] : edges) {
    if (uses.size() == 1) ++r.boundary_edges;
    if (uses.size() > 2) ++r.non_manifold_edges;
    if (uses.size() == 2) {
      const bool same = uses[0].forward == uses[1].forward;
      nbr[uses[0].face].push_back({uses[1].face, same});
      nbr[uses[1].face].push_back({uses[0].face, same});
    }
  }
  // Consistent orientation by breadth-first search over manifold edges.
  std::vector<int> flip(work.num_faces(), -1);
  int conflicts = 0;
  for (int s = 0; s < work.num_faces(); ++s) {
    if (flip[s] >= 0) continue;
    // Seed each patch with the orientation most of its faces will keep: start unflipped.
    std::vector<int> patch;
    std::queue<int> q;
    flip[s] = 0;
    q.push(s);
    while (!q.empty()) {
      const int f = q.front();
      q.pop();
      patch.push_back(f);
      for (auto [g, same] : nbr[f]) {
        const int want = flip[f] ^ (same ? 1 : 0);
        if (flip[g] < 0) {
          flip[g] = want;
          q.push(g);
        } else if (flip[g] != want) {
          ++conflicts;
        }
      }
    }
    // Flip the minority, so a mostly right patch changes least.
    const int flipped = static_cast<int>(
        std::count_if(patch.begin(), patch.end(), [&](int f) { return flip[f] == 1; }));
    if (2 * flipped > static_cast<int>(patch.size()))
      for (int f : patch) flip[f] ^= 1;
  }
  for (int f = 0; f < work.num_faces(); ++f)
    if (flip[f] == 1) {
      std::swap(work.faces(f, 1), work.faces(f, 2));
      ++r.flipped_faces;
    }
  if (r.flipped_faces)
    Add(r.warnings, name, "inconsistent_orientation", r.flipped_faces,
        Plural(r.flipped_faces, "face was", "faces were") +
            " oriented against their neighbours, flipped",
        opt.repair);
  if (conflicts)
    Add(r.warnings, name, "unorientable", conflicts / 2,
        "cannot be oriented consistently everywhere (" +
            Plural(conflicts / 2, "conflict", "conflicts") +
            ", non-orientable or self-overlapping)",
        false);

  // Pieces; flip those that enclose negative volume.
  std::vector<int> comp;
  r.components = FaceComponents(work, &comp);
  {
    std::vector<double> vol(r.components, 0.0);
    const Vector3d ref = work.vertices.colwise().mean().transpose();
    for (int f = 0; f < work.num_faces(); ++f) {
      const Vector3d a = work.vertices.row(work.faces(f, 0)).transpose() - ref;
      const Vector3d b = work.vertices.row(work.faces(f, 1)).transpose() - ref;
      const Vector3d c = work.vertices.row(work.faces(f, 2)).transpose() - ref;
      vol[comp[f]] += a.dot(b.cross(c)) / 6.0;
    }
    for (int f = 0; f < work.num_faces(); ++f)
      if (vol[comp[f]] < 0) std::swap(work.faces(f, 1), work.faces(f, 2));
    for (double v : vol) r.inverted_components += v < 0;
    if (r.inverted_components)
      Add(r.warnings, name, "inward_orientation", r.inverted_components,
          Plural(r.inverted_components, "piece was", "pieces were") + " oriented inward, flipped",
          opt.repair);
  }
  if (r.non_manifold_edges)
    Add(r.warnings, name, "non_manifold_edges", r.non_manifold_edges,
        Plural(r.non_manifold_edges, "non-manifold edge", "non-manifold edges") +
            " (shared by more than two faces)",
        false);
  if (r.boundary_edges)
    Add(r.warnings, name, "open_boundary", r.boundary_edges,
        "is open: " + Plural(r.boundary_edges, "boundary edge", "boundary edges") +
            " (used by one face)",
        false);
  if (r.components > 1)
    Add(r.warnings, name, "several_pieces", r.components,
        "has " + std::to_string(r.components) + " separate pieces", false);

  r.volume = SignedVolume(work);
  const Vector3d box = BoundingBox(work).size();
  if (!(r.volume > 1e-9 * box.prod())) {
    std::ostringstream os;
    os << "encloses no volume (got " << r.volume << " m^3 for a " << box.transpose()
       << " m bounding box)";
    Add(r.errors, name, "no_volume", 1, os.str(), false);
  }
  if (opt.repair) m = std::move(work);
  return r;
}

ValidationReport CheckMesh(const TriMesh& mesh, const ValidateOptions& options) {
  TriMesh copy = mesh;
  ValidateOptions o = options;
  o.repair = false;
  return ValidateMesh(copy, o);
}

ValidationReport ValidateOrThrow(TriMesh& mesh, const ValidateOptions& options) {
  ValidationReport r = ValidateMesh(mesh, options);
  if (!r.ok()) {
    std::string msg;
    for (const MeshIssue& i : r.errors) msg += (msg.empty() ? "" : "; ") + i.message;
    Fail("mesh:validate: ", msg);
  }
  return r;
}

}  // namespace iwm::assets
