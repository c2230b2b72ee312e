// Mesh validation and safe repair. Owner: assets. Free functions, thread-safe on distinct
// meshes. Units: metres.
//
// Errors (the mesh cannot be simulated; ValidateMesh reports, ValidateOrThrow throws):
//   empty, non_finite (NaN/inf vertex), bad_index, absurd_size (bounding box over 1 m or
//   under 1 mm along its longest side), no_volume (encloses no positive volume).
// Warnings, repaired when options.repair (the repair changes no geometry a solver relies on):
//   duplicate_vertices   vertices closer than merge_tol_m are merged
//   degenerate_faces     faces with a repeated vertex or zero area are dropped
//   duplicate_faces      faces over the same three vertices are dropped (one is kept)
//   inconsistent_orientation  faces disagreeing with their neighbours are flipped
//   inward_orientation   a piece whose volume is negative is flipped as a whole
// Warnings reported, not repaired (the SDF's winding-number sign copes with them):
//   non_manifold_edges (an edge shared by more than two faces), open_boundary (edges used
//   by one face), several_pieces (more than one connected piece).
// Every message names the mesh (its file) and the defect with a count.
#pragma once

#include <string>
#include <vector>

#include "assets/mesh.h"

namespace iwm::assets {

struct MeshIssue {
  std::string code;     // e.g. "non_manifold_edges"
  std::string message;  // "<mesh>: <what> (...)"
  int count = 0;
  bool repaired = false;
};

struct ValidationReport {
  std::string name;
  std::vector<MeshIssue> errors, warnings;
  int merged_vertices = 0, degenerate_faces = 0, duplicate_faces = 0, flipped_faces = 0;
  int non_manifold_edges = 0, boundary_edges = 0, components = 0, inverted_components = 0;
  double volume = 0;  // after repair, m^3

  bool ok() const { return errors.empty(); }
  bool watertight() const { return non_manifold_edges == 0 && boundary_edges == 0; }
  bool clean() const { return ok() && warnings.empty(); }
  bool Has(const std::string& code) const;
  std::string Summary() const;  // one line per issue
};

struct ValidateOptions {
  bool repair = true;
  double merge_tol_m = 1e-9;
  double min_size_m = 1e-3;
  double max_size_m = 1.0;
};

// Validates and (with options.repair) repairs in place.
ValidationReport ValidateMesh(TriMesh& mesh, const ValidateOptions& options = {});
// Validates a copy, reporting what a repair would do; the mesh is untouched.
ValidationReport CheckMesh(const TriMesh& mesh, const ValidateOptions& options = {});
// ValidateMesh, then throws iwm::Error listing the errors when there are any.
ValidationReport ValidateOrThrow(TriMesh& mesh, const ValidateOptions& options = {});

}  // namespace iwm::assets
