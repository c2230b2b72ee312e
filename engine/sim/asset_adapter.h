// The simulator's view of an assets::Assembly: plug surface samples (evenly spread points plus
// points along sharp edges, where contact concentrates), the plug and socket SDFs behind the
// sim::SdfField interface, the plug's mass properties from its mesh and density, the grasp,
// the disassembly distance, the finger opening (the plug's extent across the fingers) and the
// visual meshes. SDFs are built (or loaded from the assets cache) when missing.
// Main thread (building SDFs may use the thread pool). Units: metres, kg.
#pragma once

#include <cstdint>
#include <memory>

#include "assets/assembly.h"
#include "sim/geometry.h"

namespace iwm::sim {

struct AdapterOptions {
  int surface_points = 1000;     // AutoMate samples 1000 points on the plug for its rewards
  double edge_spacing = 0.0015;  // m between points along sharp edges (0: none)
  uint64_t seed = 7;             // sampling stream
};

std::shared_ptr<const ContactAssembly> FromAssetsAssembly(assets::Assembly& a,
                                                          const AdapterOptions& options);

}  // namespace iwm::sim
