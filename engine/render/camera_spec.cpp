#include "render/camera_spec.h"

#include "core/error.h"

namespace iwm::render {

void NoiseOverrides::ApplyTo(NoiseParams* p, const std::string& who) const {
  auto set = [](const std::optional<double>& v, double* dst) {
    if (v) *dst = *v;
  };
  set(sigma_abs_m, &p->sigma_abs_m);
  set(sigma_rel, &p->sigma_rel);
  set(edge_threshold_m, &p->edge_threshold_m);
  set(edge_dropout, &p->edge_dropout);
  set(grazing_angle_deg, &p->grazing_angle_deg);
  set(grazing_dropout, &p->grazing_dropout);
  set(random_dropout, &p->random_dropout);
  set(quantum_m, &p->quantum_m);
  if (enabled) p->enabled = *enabled;
  p->Validate(who);
}

namespace {

void CheckSize(int64_t w, int64_t h, const std::string& who) {
  IWM_CHECK(w >= 1 && w <= 4096 && h >= 1 && h <= 4096, who,
            ": width and height must be in 1..4096 (got ", w, "x", h, ")");
}

// The file's sensor and the mount the request names (or its custom pose).
CameraConfig FromFile(const CameraFile& f, const CameraRequest& r, const std::string& who,
                      double* hfov, double* vfov, std::string* fit) {
  CameraConfig c;
  CheckSize(f.width, f.height, f.path);
  c.intrinsics = Intrinsics::FromFov(f.width, f.height, f.hfov_deg, f.vfov_deg, f.fit);
  if (f.near_m) c.near_m = *f.near_m;
  if (f.far_m) c.far_m = *f.far_m;
  if (f.invalid_depth) c.invalid_depth = static_cast<float>(*f.invalid_depth);
  if (f.max_triangles_per_mesh)
    c.max_triangles_per_mesh = static_cast<int>(*f.max_triangles_per_mesh);
  f.noise.ApplyTo(&c.noise, f.path + ": noise");
  *hfov = f.hfov_deg;
  *vfov = f.vfov_deg;
  *fit = f.fit;
  if (r.pose) {
    c.mount = *r.pose;
    c.name = "custom";
  } else if (r.mount == "external") {
    IWM_CHECK(f.external.has_value(), who, ": '", f.path, "' has no 'external' view table");
    const ExternalView& e = *f.external;
    CheckSize(e.width, e.height, f.path + ": external");
    c.mount = e.pose;
    *hfov = e.hfov_deg;
    *vfov = e.vfov_deg;
    *fit = "crop";
    c.intrinsics = Intrinsics::FromFov(e.width, e.height, e.hfov_deg, e.vfov_deg, "crop");
    if (e.near_m) c.near_m = *e.near_m;
    if (e.far_m) c.far_m = *e.far_m;
    c.name = r.mount;
  } else {
    auto it = f.mounts.find(r.mount);
    if (it == f.mounts.end()) {
      std::string names;
      for (const auto& kv : f.mounts) names += (names.empty() ? "" : ", ") + kv.first;
      Fail(who, ": unknown mount '", r.mount, "' (expected one of: ", names, ", external)");
    }
    c.mount = it->second;
    c.name = r.mount;
  }
  return c;
}

}  // namespace

CameraConfig ResolveCamera(const CameraFile& file, const CameraRequest& r, const std::string& who) {
  double hfov = 0, vfov = 0;
  std::string fit;
  CameraConfig c = FromFile(file, r, who, &hfov, &vfov, &fit);
  if (r.hfov_deg) hfov = *r.hfov_deg;
  if (r.vfov_deg) vfov = *r.vfov_deg;
  if (r.width || r.height || r.hfov_deg || r.vfov_deg) {
    const int64_t w = r.width.value_or(c.intrinsics.width),
                  h = r.height.value_or(c.intrinsics.height);
    CheckSize(w, h, who);
    c.intrinsics = Intrinsics::FromFov(static_cast<int>(w), static_cast<int>(h), hfov, vfov, fit);
  }
  if (r.near_m) c.near_m = *r.near_m;
  if (r.far_m) c.far_m = *r.far_m;
  if (r.invalid_depth) c.invalid_depth = static_cast<float>(*r.invalid_depth);
  if (r.max_triangles) c.max_triangles_per_mesh = static_cast<int>(*r.max_triangles);
  switch (r.noise) {
    case CameraRequest::Noise::kOff:
      c.noise.enabled = false;
      break;
    case CameraRequest::Noise::kOn:
      c.noise.enabled = true;
      break;
    case CameraRequest::Noise::kOverrides:
      r.noise_overrides.ApplyTo(&c.noise, who + ": noise");
      c.noise.enabled = true;
      break;
  }
  return c;
}

}  // namespace iwm::render
