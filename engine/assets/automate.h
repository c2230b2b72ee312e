// Loader for a directory in the IsaacGymEnvs AutoMate layout (as ../shared/assets/automate):
//   mesh/<id>/asset_plug.obj, mesh/<id>/asset_socket.obj   metres, assembled pose
//   urdf/<id>_plug.urdf, urdf/<id>_socket.urdf             optional; when present, the mesh
//                                                          file and scale come from them
//   plug_grasps.json        {"asset_<id>": [x, y, z, qw, qx, qy, qz]}  hand pose in plug frame
//   disassembly_dist.json   {"asset_<id>": metres}
//   automate_asset_info.yaml  asset_<id>: {<id>_plug: {density, friction}, <id>_socket: {...}}
// The json and yaml files may sit at the top or in data/ and yaml/ subfolders (as in the
// repository). No per-id special cases: every assembly goes through the same validation and
// repair, so ids never seen before load the same way. The data stays where it is: nothing is
// copied. Owner: assets. Main thread (uses the global pool inside).
#pragma once

#include <string>
#include <vector>

#include "assets/assembly.h"

namespace iwm::assets {

struct AutomateOptions {
  std::vector<std::string> ids;  // empty: every id found under mesh/
  bool measure = true;           // compute clearance and geometric disassembly distance
  bool progress = true;          // show a progress line
};

// Ids with both meshes under dir/mesh/, sorted. Throws naming dir when it is not an AutoMate
// directory.
std::vector<std::string> ListAutomateIds(const std::string& dir);

// Loads the selected assemblies (validated and repaired). Errors name the id and the file.
std::vector<Assembly> LoadAutomate(const std::string& dir, const AutomateOptions& options = {});

}  // namespace iwm::assets
