// Our own assembly format (docs/assets.md):
//   <dir>/index.json            {"format": "iwm-assemblies-1", "ids": [...], "generator": {...}}
//   <dir>/<id>/plug.obj, socket.obj     metres, assembly frame
//   <dir>/<id>/assembly.json    id, source, family, params, grasp {position, quat_wxyz},
//                               disassembly_dist_m, clearance_m, densities, frictions
// Owner: assets. Main thread. Files are written atomically; loading validates every mesh
// and names the file and field of any defect.
#pragma once

#include <string>
#include <vector>

#include "assets/assembly.h"

namespace iwm::assets {

constexpr const char* kAssemblyFormat = "iwm-assemblies-1";

void SaveAssembly(const Assembly& a, const std::string& dir);  // writes <dir>/<a.id>/...
void WriteIndex(const std::string& dir, const std::vector<std::string>& ids, const Json& generator);
// Loads every assembly listed in <dir>/index.json (or the ids given). measure: recompute
// clearance and disassembly distance from the meshes (otherwise the stored values are used).
std::vector<Assembly> LoadAssemblies(const std::string& dir,
                                     const std::vector<std::string>& ids = {},
                                     bool measure = false);
std::vector<std::string> ListAssemblyIds(const std::string& dir);

}  // namespace iwm::assets
