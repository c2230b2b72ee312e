// The rules that make a depth camera's configuration from a camera scene file
// (scenes/cameras.lua: the sensor, named mounts on the hand, the external view) and a
// request (a mount by name or a custom pose, and overrides). bind/ reads the Lua tables into
// these structs and calls ResolveCamera; every default, precedence and error lives here.
// Owner: render engineer. Plain data; units metres and degrees; poses X_HC (camera.h).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "core/pose.h"
#include "render/camera.h"
#include "render/noise.h"

namespace iwm::render {

// Some of NoiseParams' values (a scene file's noise table, a request's noise table).
struct NoiseOverrides {
  std::optional<bool> enabled;
  std::optional<double> sigma_abs_m, sigma_rel, edge_threshold_m, edge_dropout, grazing_angle_deg,
      grazing_dropout, random_dropout, quantum_m;
  // Writes the given values into p, then validates it (errors name who).
  void ApplyTo(NoiseParams* p, const std::string& who) const;
};

// The external view: a world-frame camera for videos and figures.
struct ExternalView {
  Pose pose;  // X_WC
  double hfov_deg = 40, vfov_deg = 30;
  int width = 320, height = 240;
  std::optional<double> near_m, far_m;
};

// What a camera scene file declares.
struct CameraFile {
  std::string path;  // for messages
  double hfov_deg = kD435DepthHfovDeg, vfov_deg = kD435DepthVfovDeg;
  std::string fit = "crop";
  int width = 96, height = 96;
  std::optional<double> near_m, far_m, invalid_depth;
  std::optional<int64_t> max_triangles_per_mesh;
  NoiseOverrides noise;
  std::map<std::string, Pose> mounts;
  std::optional<ExternalView> external;
};

// What a caller asks for.
struct CameraRequest {
  std::string mount = "default";  // a name of the file's mounts, or "external"
  std::optional<Pose> pose;       // a custom mount instead (named "custom")
  std::optional<int64_t> width, height;
  std::optional<double> hfov_deg, vfov_deg, near_m, far_m, invalid_depth;
  std::optional<int64_t> max_triangles;
  // Noise is off unless asked for: on with the file's parameters, or with overrides of them.
  enum class Noise { kOff, kOn, kOverrides } noise = Noise::kOff;
  NoiseOverrides noise_overrides;
};

// The configuration: the file's sensor (FromFov with its fit; the external view: its own
// intrinsics, crop), the mount, then the request's overrides (a new size or field of view
// recomputes the intrinsics from the resulting angles). Errors name who, the file and the
// key: an unknown mount (listing the file's), a file without the external view, sizes
// outside 1..4096, and whatever CameraConfig::Validate refuses.
CameraConfig ResolveCamera(const CameraFile& file, const CameraRequest& request,
                           const std::string& who);

}  // namespace iwm::render
