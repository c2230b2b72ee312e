// Procedural plug/socket generator: seeded families of prismatic assemblies that differ in
// the strategy insertion needs (see docs/assets.md for every family and parameter).
// Owner: assets. GenerateAssembly is a pure function of (seed, index, options): thread-safe.
// Units: metres. Frame: the assembly frame of assembly.h (socket base at z = 0, plug fully
// inserted, resting on the pocket floor). Geometry is exact by construction: every plug edge
// faces a socket edge parallel to it at exactly the clearance (mitred offsets), so the
// measured clearance equals the parameter. Meshes are watertight, manifold and outward.
// Determinism: geometry code is compiled with -ffp-contract=off and uses no libm
// transcendental (polygon.h), and the written files use fixed formatting, so the same seed
// gives the same bytes on every machine.
#pragma once

#include <string>
#include <vector>

#include "assets/assembly.h"

namespace iwm::assets {

// The families, in the order the generator cycles through them.
const std::vector<std::string>& GeneratorFamilies();

struct GeneratorOptions {
  uint64_t seed = 1;
  int count = 100;
  int first_id = 1;                   // ids are five digits: first_id, first_id + 1, ...
  std::vector<std::string> families;  // empty: all, cycled
  double min_clearance_m = 0.0001, max_clearance_m = 0.001;
  double min_size_m = 0.008, max_size_m = 0.040;
  bool chamfer = true;  // allow chamfered entries (about half of them)
};

// Explicit parameters of one assembly (what a JSON "params" holds); GenerateAssembly draws
// them, BuildAssembly turns them into meshes.
struct ShapeParams {
  std::string family;
  double size_m = 0.02;  // characteristic width of the plug section
  double aspect = 1.0;   // rectangle / oval / L / T / cross proportions
  double plug_height_m = 0.03;
  double pocket_depth_m = 0.015;
  double floor_m = 0.005;  // socket material under the pocket
  double wall_m = 0.006;   // socket material around the pocket (minimum)
  double clearance_m = 0.0005;
  double chamfer_m = 0;        // socket entry chamfer (0 = none)
  std::string outer = "box";   // socket outer shape: box, cylinder, hexagon
  int points = 5;              // star points
  double inner_ratio = 0.5;    // star inner/outer radius; keyed: flat/tab depth ratio
  std::string key = "flat";    // keyed_round: flat or tab
  double grip_depth_m = 0.01;  // fingertip centre below the plug top

  Json ToJson() const;
  static ShapeParams FromJson(const Json& j, const std::string& where);
};

// Draws the parameters of assembly `index` (0-based) of a generated set.
ShapeParams DrawParams(const GeneratorOptions& options, int index);
// Builds plug and socket meshes, grasp and metadata. Throws on impossible parameters.
Assembly BuildAssembly(const ShapeParams& params, const std::string& id);
// Rotational symmetry order of a family's section (0 = full, 1 = none).
int SymmetryOrder(const ShapeParams& params);

// Generates options.count assemblies into dir (our format, assembly_io.h) and returns them.
std::vector<Assembly> Generate(const GeneratorOptions& options, const std::string& dir);

// The default set: seed kDefaultSeed, 100 assemblies, generated on first use into
// <cache>/generated-v<kGeneratorVersion>-<seed> and loaded from there afterwards.
constexpr uint64_t kDefaultSeed = 20261214;
constexpr int kGeneratorVersion = 1;
std::string DefaultSetDir(const std::string& cache_dir = "");
std::vector<Assembly> LoadDefaultSet(const std::string& cache_dir = "",
                                     const std::vector<std::string>& ids = {});

}  // namespace iwm::assets
