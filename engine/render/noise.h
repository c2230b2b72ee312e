// The depth sensor noise model: what turns an exact rendered depth image into one that
// looks like a stereo depth camera's (RealSense D435-like). Applied after rendering,
// in place, drawing from a caller-owned Rng, so the same image, parameters and RNG state
// always give the same bytes.
// Owner: render engineer. Threading: ApplyNoise is reentrant (it uses a per-thread
// scratch buffer); the Rng must not be shared between threads.
// Units: metres, degrees. Model, applied in this order to each valid pixel with depth z:
//   1. missing at depth discontinuities: if a 4-neighbour differs by more than
//      edge_threshold_m (or is invalid), the pixel is dropped with probability edge_dropout;
//   2. missing on grazing surfaces: if the angle between the surface normal (from the
//      back-projected neighbours) and the viewing ray exceeds grazing_angle_deg, the pixel
//      is dropped with probability grazing_dropout;
//   3. random dropout with probability random_dropout;
//   4. Gaussian noise: z += N(0, sigma), sigma = sigma_abs_m + sigma_rel * z;
//   5. quantisation: z = quantum_m * round(z / quantum_m) (quantum_m = 0: none);
//   6. pixels that leave [near, far] after 4-5 become invalid.
// Decisions 1-2 look at the clean image, never at already noised neighbours.
#pragma once

#include <span>
#include <string>

#include "core/rng.h"

namespace iwm::render {

struct Intrinsics;

struct NoiseParams {
  bool enabled = false;
  double sigma_abs_m = 0.0;         // Gaussian std at depth 0
  double sigma_rel = 0.002;         // Gaussian std per metre of depth (0.2%)
  double edge_threshold_m = 0.01;   // depth jump that counts as a discontinuity
  double edge_dropout = 0.5;        // probability an edge pixel is missing
  double grazing_angle_deg = 75.0;  // incidence angle beyond which pixels may be missing
  double grazing_dropout = 0.5;     // probability such a pixel is missing
  double random_dropout = 0.0;      // probability any valid pixel is missing
  double quantum_m = 0.001;         // depth unit (D435 default: 1 mm); 0 = no quantisation

  // Throws iwm::Error "<fname>: noise.<field> ..." for negative values or probabilities
  // outside [0, 1].
  void Validate(const std::string& fname) const;
};

// Applies the model to img (width*height floats, layout of camera.h) in place.
void ApplyNoise(const NoiseParams& params, const Intrinsics& intrinsics, double near_m,
                double far_m, float invalid_depth, std::span<float> img, Rng& rng);

}  // namespace iwm::render
