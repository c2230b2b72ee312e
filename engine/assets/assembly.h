// Assembly: one plug/socket pair with everything the simulator and camera need.
// Owner: assets (loaders and the generator make them; sim and render read them).
// An Assembly is built on the main thread, then shared read-only; SDFs are built once by
// BuildSdfs and are thread-safe to query.
// Frames and units: metres. Both meshes are in the assembly frame A: z up, the socket's base
// at z = 0, the plug modelled in its fully inserted pose (the AutoMate convention). The plug's
// body frame P coincides with A at the inserted pose, so plug points are given in P.
// grasp is X_PH, the pose of the Franka hand (palm) in the plug frame, hand z pointing down
// towards the plug; the fingertip centre is 0.1034 m further along hand z.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "assets/mesh.h"
#include "assets/mesh_validate.h"
#include "assets/sdf.h"
#include "core/json.h"
#include "core/pose.h"

namespace iwm::assets {

constexpr double kFingertipOffsetM = 0.1034;  // hand origin -> fingertip centre along hand z

struct Assembly {
  std::string id;      // five digits, e.g. "00015"
  std::string source;  // "automate" or "generated"
  std::string family;  // generator family ("" for AutoMate)
  std::string dir;     // where it was loaded from
  std::shared_ptr<const TriMesh> plug, socket;
  std::shared_ptr<const Sdf> plug_sdf, socket_sdf;  // null until BuildSdfs
  Pose grasp;                                       // X_PH
  double disassembly_dist_m = 0;  // the data set's value (AutoMate json, or the generator's)
  double plug_density = 8000, socket_density = 8000;  // kg/m^3
  double plug_friction = 0.5, socket_friction = 0.5;
  double clearance_m = std::numeric_limits<double>::quiet_NaN();              // measured
  double geometric_disassembly_m = std::numeric_limits<double>::quiet_NaN();  // measured
  ValidationReport plug_report, socket_report;
  Json params = Json::object();  // generator parameters (empty for AutoMate)

  // Throws a named error if the meshes are missing or the SDFs were not built.
  const Sdf& SocketSdf() const;
  const Sdf& PlugSdf() const;
};

struct ClearanceOptions {
  double seat_ignore_m =
      0.001;            // plug points this close above the plug's lowest point are the seat
  int samples = 20000;  // random surface samples on the plug (plus all its vertices)
  uint64_t seed = 7;
};

// Minimum signed gap between the plug's surface and the socket's in the assembled pose,
// ignoring the seat; negative where the data interpenetrates. Exact point-to-mesh distances.
double MeasureClearance(const TriMesh& plug, const TriMesh& socket,
                        const ClearanceOptions& options = {});

// The lift along the socket axis (+z) at which the plug no longer overlaps the socket's
// bounding region: socket top minus the lowest plug point above the socket's footprint.
double MeasureDisassemblyDistance(const TriMesh& plug, const TriMesh& socket);

// Fills clearance_m and geometric_disassembly_m.
void Measure(Assembly& a, const ClearanceOptions& options = {});

// Builds (or loads from cache_dir) the plug and socket SDFs. The voxel follows the measured
// clearance (SdfOptions::gap_m) unless base.voxel_m is set.
void BuildSdfs(Assembly& a, const SdfOptions& base = {}, const std::string& cache_dir = "");

// The default cache directory: $IWM_CACHE_DIR, else $XDG_CACHE_HOME/insertionwm, else
// $HOME/.cache/insertionwm.
std::string DefaultCacheDir();

// Split helpers: ids sorted; the last 10 (or fewer when the set is small, at most half) are
// the test split, as in the paper.
struct IdSplit {
  std::vector<std::string> train, test;
};
IdSplit SplitIds(std::vector<std::string> ids, int num_test = 10);

// A JSON summary (what assembly:info() returns and the generator writes).
Json AssemblyInfo(const Assembly& a);

// Checks that id is five decimal digits; throws "<fname>: ..." otherwise.
void CheckId(const std::string& id, const char* fname);

}  // namespace iwm::assets
