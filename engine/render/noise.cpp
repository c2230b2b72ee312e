#include "render/noise.h"

#include <cmath>
#include <vector>

#include "core/error.h"
#include "render/camera.h"

namespace iwm::render {

void NoiseParams::Validate(const std::string& fname) const {
  auto non_negative = [&](double v, const char* field) {
    IWM_CHECK(std::isfinite(v) && v >= 0, fname, ": noise.", field,
              " must be finite and >= 0 (got ", v, ")");
  };
  auto probability = [&](double v, const char* field) {
    IWM_CHECK(std::isfinite(v) && v >= 0 && v <= 1, fname, ": noise.", field,
              " must be a probability in [0, 1] (got ", v, ")");
  };
  non_negative(sigma_abs_m, "sigma_abs_m");
  non_negative(sigma_rel, "sigma_rel");
  non_negative(edge_threshold_m, "edge_threshold_m");
  non_negative(quantum_m, "quantum_m");
  probability(edge_dropout, "edge_dropout");
  probability(grazing_dropout, "grazing_dropout");
  probability(random_dropout, "random_dropout");
  IWM_CHECK(std::isfinite(grazing_angle_deg) && grazing_angle_deg >= 0 && grazing_angle_deg <= 90,
            fname, ": noise.grazing_angle_deg must be in [0, 90] (got ", grazing_angle_deg, ")");
}

namespace {

// Back-projected camera-frame point of pixel (r, c) at depth z.
inline Eigen::Vector3d BackProject(const Intrinsics& k, int r, int c, double z) {
  return {z * (c + 0.5 - k.cx) / k.fx, z * (r + 0.5 - k.cy) / k.fy, z};
}

}  // namespace

void ApplyNoise(const NoiseParams& p, const Intrinsics& k, double near_m, double far_m,
                float invalid_depth, std::span<float> img, Rng& rng) {
  const int W = k.width, H = k.height;
  IWM_CHECK(img.size() == static_cast<size_t>(W) * H, "iwm.render.noise: image has ",
            img.size(), " pixels (expected ", W, "x", H, ")");
  thread_local std::vector<float> clean;
  clean.assign(img.begin(), img.end());
  auto valid = [&](int r, int c) {
    const float z = clean[static_cast<size_t>(r) * W + c];
    return z != invalid_depth;
  };
  const double cos_graze = std::cos(p.grazing_angle_deg * M_PI / 180.0);
  const bool check_edges = p.edge_dropout > 0;
  const bool check_grazing = p.grazing_dropout > 0 && p.grazing_angle_deg < 90;
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      const size_t i = static_cast<size_t>(r) * W + c;
      const float z = clean[i];
      if (z == invalid_depth) continue;
      // 1. discontinuities (an invalid neighbour counts as one; the image border does not).
      bool edge = false;
      if (check_edges) {
        const int dr[4] = {-1, 1, 0, 0}, dc[4] = {0, 0, -1, 1};
        for (int n = 0; n < 4 && !edge; ++n) {
          const int rr = r + dr[n], cc = c + dc[n];
          if (rr < 0 || rr >= H || cc < 0 || cc >= W) continue;
          if (!valid(rr, cc) || std::abs(clean[static_cast<size_t>(rr) * W + cc] - z) >
                                    p.edge_threshold_m)
            edge = true;
        }
        if (edge && rng.Uniform() < p.edge_dropout) {
          img[i] = invalid_depth;
          continue;
        }
      }
      // 2. grazing incidence, from the normal of the back-projected neighbours (central
      //    differences where both sides are valid and continuous, else one-sided).
      if (check_grazing && !edge) {
        auto side = [&](int rr, int cc, Eigen::Vector3d* q) {
          if (rr < 0 || rr >= H || cc < 0 || cc >= W || !valid(rr, cc)) return false;
          const float zn = clean[static_cast<size_t>(rr) * W + cc];
          *q = BackProject(k, rr, cc, zn);
          return true;
        };
        const Eigen::Vector3d P = BackProject(k, r, c, z);
        Eigen::Vector3d a, b, du, dv;
        const bool ok_r = side(r, c + 1, &a), ok_l = side(r, c - 1, &b);
        const bool have_u = ok_r || ok_l;
        if (have_u) du = ok_r && ok_l ? Eigen::Vector3d(a - b) : ok_r ? Eigen::Vector3d(a - P)
                                                                       : Eigen::Vector3d(P - b);
        const bool ok_d = side(r + 1, c, &a), ok_t = side(r - 1, c, &b);
        const bool have_v = ok_d || ok_t;
        if (have_v) dv = ok_d && ok_t ? Eigen::Vector3d(a - b) : ok_d ? Eigen::Vector3d(a - P)
                                                                       : Eigen::Vector3d(P - b);
        if (have_u && have_v) {
          const Eigen::Vector3d nrm = du.cross(dv);
          const double len = nrm.norm() * P.norm();
          if (len > 0 && std::abs(nrm.dot(P)) / len < cos_graze &&
              rng.Uniform() < p.grazing_dropout) {
            img[i] = invalid_depth;
            continue;
          }
        }
      }
      // 3. random dropout.
      if (p.random_dropout > 0 && rng.Uniform() < p.random_dropout) {
        img[i] = invalid_depth;
        continue;
      }
      // 4-6. Gaussian, quantisation, range.
      double zn = z;
      const double sigma = p.sigma_abs_m + p.sigma_rel * z;
      if (sigma > 0) zn += sigma * rng.Normal();
      if (p.quantum_m > 0) zn = p.quantum_m * std::round(zn / p.quantum_m);
      img[i] = (zn >= near_m && zn <= far_m) ? static_cast<float>(zn) : invalid_depth;
    }
  }
}

}  // namespace iwm::render
