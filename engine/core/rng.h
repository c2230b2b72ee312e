// Rng: the engine's one random number generator, seeded explicitly and splittable.
// A stream is identified by (seed, stream id); Split(k) derives child stream k
// deterministically, so every env and component gets an independent stream that does
// not depend on thread count or scheduling. Not thread-safe: one Rng per thread of use.
// Generator: xoshiro256** seeded through splitmix64 (public-domain algorithms, written here).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace iwm {

class Rng {
 public:
  explicit Rng(uint64_t seed = 0, uint64_t stream = 0);

  // A child generator, independent of this one and of children with other ids.
  // Does not advance this generator.
  Rng Split(uint64_t child_id) const;

  uint64_t NextU64();
  uint32_t NextU32() { return static_cast<uint32_t>(NextU64() >> 32); }
  double Uniform();                      // [0, 1), 53 bits
  double Uniform(double lo, double hi);  // [lo, hi)
  float UniformF();                      // [0, 1), 24 bits
  double Normal();                       // standard normal (Box-Muller, cached pair)
  float NormalF() { return static_cast<float>(Normal()); }
  uint64_t Below(uint64_t n);  // uniform integer in [0, n), unbiased

  uint64_t seed() const { return seed_; }
  uint64_t stream() const { return stream_; }

  // Full state, for checkpoints: seed, stream, the four words and the cached normal.
  struct State {
    uint64_t seed, stream;
    std::array<uint64_t, 4> s;
    bool has_spare;
    double spare;
  };
  State GetState() const;
  void SetState(const State& st);
  std::string StateString() const;  // hex words, for JSON records
  static Rng FromStateString(const std::string& text);

 private:
  uint64_t seed_, stream_;
  std::array<uint64_t, 4> s_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

// The process-wide default seed (iwm.set_seed); components derive their streams from it
// when a caller gives no seed of its own. Default 1.
uint64_t GlobalSeed();
void SetGlobalSeed(uint64_t seed);

}  // namespace iwm
