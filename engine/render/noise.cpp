#include "render/noise.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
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

// Standard normals by Marsaglia's polar method, two per accepted pair: no sin/cos, which
// made Box-Muller (Rng::Normal) 40% of the noise model's time. Deterministic given rng.
class PolarNormal {
 public:
  explicit PolarNormal(Rng& rng) : rng_(rng) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * rng_.Uniform() - 1.0;
      v = 2.0 * rng_.Uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double m = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * m;
    has_spare_ = true;
    return u * m;
  }

 private:
  Rng& rng_;
  bool has_spare_ = false;
  double spare_ = 0;
};

}  // namespace

void ApplyNoise(const NoiseParams& p, const Intrinsics& k, double near_m, double far_m,
                float invalid_depth, std::span<float> img, Rng& rng) {
  const int W = k.width, H = k.height;
  IWM_CHECK(img.size() == static_cast<size_t>(W) * H, "iwm.render.noise: image has ", img.size(),
            " pixels (expected ", W, "x", H, ")");
  // Per-thread scratch, sized once: the clean image and the ray slopes of rows and columns.
  thread_local std::vector<float> clean, ray_x, ray_y;
  clean.assign(img.begin(), img.end());
  ray_x.resize(W);
  ray_y.resize(H);
  for (int c = 0; c < W; ++c) ray_x[c] = static_cast<float>((c + 0.5 - k.cx) / k.fx);
  for (int r = 0; r < H; ++r) ray_y[r] = static_cast<float>((r + 0.5 - k.cy) / k.fy);
  const float* z0 = clean.data();
  const float bad = invalid_depth;
  const float edge_t = static_cast<float>(p.edge_threshold_m);
  const double cos_graze = std::cos(p.grazing_angle_deg * M_PI / 180.0);
  const float cos2 = static_cast<float>(cos_graze * cos_graze);
  const bool check_edges = p.edge_dropout > 0;
  const bool check_grazing = p.grazing_dropout > 0 && p.grazing_angle_deg < 90;
  // Camera-frame point of pixel (r, c) with depth z.
  PolarNormal normal(rng);
  const double inv_quantum = p.quantum_m > 0 ? 1.0 / p.quantum_m : 0.0;
  auto point = [&](int r, int c, float z) {
    return Eigen::Vector3f(z * ray_x[c], z * ray_y[r], z);
  };
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      const size_t i = static_cast<size_t>(r) * W + c;
      const float z = z0[i];
      if (z == bad) continue;
      const bool has_u = c > 0, has_d = c<W - 1, has_t = r> 0, has_b = r < H - 1;
      const float zl = has_u ? z0[i - 1] : z, zr = has_d ? z0[i + 1] : z;
      const float zt = has_t ? z0[i - W] : z, zb = has_b ? z0[i + W] : z;
      // 1. discontinuities (an invalid neighbour counts as one; the image border does not).
      bool edge = false;
      if (check_edges) {
        edge = zl == bad || zr == bad || zt == bad || zb == bad || std::abs(zl - z) > edge_t ||
               std::abs(zr - z) > edge_t || std::abs(zt - z) > edge_t || std::abs(zb - z) > edge_t;
        if (edge && rng.Uniform() < p.edge_dropout) {
          img[i] = bad;
          continue;
        }
      }
      // 2. grazing incidence, from the normal of the back-projected neighbours (central
      //    differences where both sides are valid, else one-sided).
      if (check_grazing && !edge) {
        const Eigen::Vector3f P = point(r, c, z);
        const bool ok_r = has_d && zr != bad, ok_l = has_u && zl != bad;
        const bool ok_b = has_b && zb != bad, ok_t = has_t && zt != bad;
        if ((ok_r || ok_l) && (ok_b || ok_t)) {
          const Eigen::Vector3f a = ok_r ? point(r, c + 1, zr) : P,
                                b = ok_l ? point(r, c - 1, zl) : P;
          const Eigen::Vector3f d = ok_b ? point(r + 1, c, zb) : P,
                                t = ok_t ? point(r - 1, c, zt) : P;
          const Eigen::Vector3f nrm = (a - b).cross(d - t);
          const float dot = nrm.dot(P);
          const float len2 = nrm.squaredNorm() * P.squaredNorm();
          if (len2 > 0 && dot * dot < cos2 * len2 && rng.Uniform() < p.grazing_dropout) {
            img[i] = bad;
            continue;
          }
        }
      }
      // 3. random dropout.
      if (p.random_dropout > 0 && rng.Uniform() < p.random_dropout) {
        img[i] = bad;
        continue;
      }
      // 4-6. Gaussian, quantisation, range.
      double zn = z;
      const double sigma = p.sigma_abs_m + p.sigma_rel * z;
      if (sigma > 0) zn += sigma * normal();
      if (p.quantum_m > 0) zn = p.quantum_m * std::floor(zn * inv_quantum + 0.5);
      img[i] = (zn >= near_m && zn <= far_m) ? static_cast<float>(zn) : bad;
    }
  }
}

}  // namespace iwm::render
