// The noise model's statistics match its parameters.
#include "render/noise.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/error.h"
#include "render/camera.h"
#include "test_scenes.h"

namespace iwm::render {
namespace {

NoiseParams Quiet() {
  NoiseParams p;
  p.enabled = true;
  p.sigma_abs_m = 0;
  p.sigma_rel = 0;
  p.edge_dropout = 0;
  p.grazing_dropout = 0;
  p.random_dropout = 0;
  p.quantum_m = 0;
  return p;
}

const Intrinsics kK = Intrinsics::FromFov(96, 96, kD435DepthHfovDeg, kD435DepthVfovDeg);

TEST(Noise, GaussianMeanAndStdFollowDepth) {
  NoiseParams p = Quiet();
  p.sigma_abs_m = 0.001;
  p.sigma_rel = 0.01;
  Rng rng(3);
  for (double z : {0.2, 0.8}) {
    double sum = 0, sum2 = 0;
    size_t n = 0;
    for (int rep = 0; rep < 10; ++rep) {
      std::vector<float> img(96 * 96, static_cast<float>(z));
      ApplyNoise(p, kK, 0.01, 5.0, 0.0f, img, rng);
      for (float d : img) {
        sum += d - z;
        sum2 += (d - z) * (d - z);
        ++n;
      }
    }
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
    const double sigma = 0.001 + 0.01 * z;
    EXPECT_LT(std::abs(mean), 4 * sigma / std::sqrt(double(n))) << z;
    EXPECT_NEAR(sd / sigma, 1.0, 0.03) << z;  // n = 92160: relative s.e. 0.23%
  }
}

TEST(Noise, QuantisationRoundsToTheDepthUnit) {
  NoiseParams p = Quiet();
  p.sigma_rel = 0.005;
  p.quantum_m = 0.001;
  Rng rng(4);
  std::vector<float> img(96 * 96, 0.4321f);
  ApplyNoise(p, kK, 0.01, 5.0, 0.0f, img, rng);
  int distinct_off_grid = 0;
  for (float d : img) {
    const double units = d / 0.001;
    if (std::abs(units - std::round(units)) > 1e-3) ++distinct_off_grid;
  }
  EXPECT_EQ(distinct_off_grid, 0);
}

TEST(Noise, RandomDropoutRate) {
  NoiseParams p = Quiet();
  p.random_dropout = 0.2;
  Rng rng(5);
  std::vector<float> img(96 * 96, 0.5f);
  ApplyNoise(p, kK, 0.01, 5.0, 0.0f, img, rng);
  size_t dropped = 0;
  for (float d : img) dropped += d == 0.0f;
  const double rate = double(dropped) / img.size(), se = std::sqrt(0.2 * 0.8 / img.size());
  EXPECT_NEAR(rate, 0.2, 4 * se);
}

TEST(Noise, DiscontinuityPixelsDropWithTheirProbability) {
  NoiseParams p = Quiet();
  p.edge_dropout = 0.5;
  p.edge_threshold_m = 0.01;
  // Left half at 0.3 m, right half at 0.5 m: columns 47 and 48 are edge pixels.
  std::vector<float> base(96 * 96);
  for (int r = 0; r < 96; ++r)
    for (int c = 0; c < 96; ++c) base[r * 96 + c] = c < 48 ? 0.3f : 0.5f;
  Rng rng(6);
  size_t edge_dropped = 0, edge_total = 0, other_dropped = 0;
  for (int rep = 0; rep < 20; ++rep) {
    std::vector<float> img = base;
    ApplyNoise(p, kK, 0.01, 5.0, 0.0f, img, rng);
    for (int r = 0; r < 96; ++r)
      for (int c = 0; c < 96; ++c) {
        const bool edge = c == 47 || c == 48;
        const bool dropped = img[r * 96 + c] == 0.0f;
        if (edge) {
          ++edge_total;
          edge_dropped += dropped;
        } else {
          other_dropped += dropped;
        }
      }
  }
  const double rate = double(edge_dropped) / edge_total;
  EXPECT_NEAR(rate, 0.5, 4 * std::sqrt(0.25 / edge_total));
  EXPECT_EQ(other_dropped, 0u);
  // A step below the threshold is not an edge.
  std::vector<float> gentle(96 * 96);
  for (int i = 0; i < 96 * 96; ++i) gentle[i] = (i % 96) < 48 ? 0.3f : 0.305f;
  ApplyNoise(p, kK, 0.01, 5.0, 0.0f, gentle, rng);
  for (float d : gentle) ASSERT_NE(d, 0.0f);
}

TEST(Noise, GrazingSurfacesDropAndFacingOnesDoNot) {
  NoiseParams p = Quiet();
  p.grazing_angle_deg = 70;
  p.grazing_dropout = 0.6;
  CameraConfig c = testing::TestConfig();
  const DepthCamera cam(c);
  auto dropped_fraction = [&](double tilt_deg) {
    Scene s;
    s.Add(MakePlane(20, 20),
          Pose(Eigen::Vector3d(0, 0, 0.5), Eigen::Quaterniond(Eigen::AngleAxisd(
                                               tilt_deg * M_PI / 180, Eigen::Vector3d::UnitY()))),
          "plane", 0);
    std::vector<float> img(cam.num_pixels());
    cam.RenderFromCamera(s, Pose(), img);
    // Count only pixels whose viewing angle is clearly on one side of the threshold.
    const Eigen::Vector3d n = Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitY()) *
                              Eigen::Vector3d::UnitZ();
    std::vector<char> judged(img.size(), 0);
    std::vector<float> clean = img;
    Rng rng(9);
    ApplyNoise(p, c.intrinsics, c.near_m, c.far_m, 0.0f, img, rng);
    size_t total = 0, dropped = 0;
    for (int r = 1; r < 95; ++r)
      for (int col = 1; col < 95; ++col) {
        const size_t i = r * 96 + col;
        if (clean[i] == 0.0f) continue;
        const Eigen::Vector3d ray =
            Eigen::Vector3d((col + 0.5 - 48) / c.intrinsics.fx, (r + 0.5 - 48) / c.intrinsics.fy, 1)
                .normalized();
        const double angle = std::acos(std::abs(n.dot(ray))) * 180 / M_PI;
        if (std::abs(angle - 70) < 3) continue;
        if ((angle > 70) != (tilt_deg > 70)) continue;
        ++total;
        dropped += img[i] == 0.0f;
      }
    return std::pair<double, size_t>(total ? double(dropped) / total : -1.0, total);
  };
  const auto [facing, n_facing] = dropped_fraction(20);
  EXPECT_GT(n_facing, 5000u);
  EXPECT_EQ(facing, 0.0);
  const auto [grazing, n_grazing] = dropped_fraction(82);
  EXPECT_GT(n_grazing, 1000u);
  EXPECT_NEAR(grazing, 0.6, 4 * std::sqrt(0.24 / n_grazing));
}

TEST(Noise, BadParametersAreNamed) {
  NoiseParams p;
  p.sigma_rel = -1;
  try {
    p.Validate("iwm.render.camera");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("noise.sigma_rel"), std::string::npos) << e.what();
  }
  p = NoiseParams();
  p.grazing_angle_deg = 120;
  EXPECT_THROW(p.Validate("x"), Error);
}

}  // namespace
}  // namespace iwm::render
