#include "core/rng.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/error.h"

namespace iwm {
namespace {

uint64_t SplitMix64(uint64_t& x) {
  uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

// Mixes two words into one with good avalanche (used to derive stream keys).
uint64_t Mix(uint64_t a, uint64_t b) {
  uint64_t x = a ^ Rotl(b * 0xD1342543DE82EF95ull, 31);
  SplitMix64(x);
  return SplitMix64(x);
}

}  // namespace

Rng::Rng(uint64_t seed, uint64_t stream) : seed_(seed), stream_(stream) {
  uint64_t x = Mix(seed, stream ^ 0x5851F42D4C957F2Dull);
  for (auto& w : s_) w = SplitMix64(x);
  if ((s_[0] | s_[1] | s_[2] | s_[3]) == 0) s_[0] = 1;
}

Rng Rng::Split(uint64_t child_id) const {
  return Rng(seed_, Mix(stream_ + 0x632BE59BD9B4E019ull, child_id));
}

uint64_t Rng::NextU64() {
  const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = Rotl(s_[3], 45);
  return result;
}

double Rng::Uniform() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }

double Rng::Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }

float Rng::UniformF() { return static_cast<float>(NextU64() >> 40) * 0x1.0p-24f; }

double Rng::Normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u1 = Uniform();
  while (u1 <= 0.0) u1 = Uniform();
  const double u2 = Uniform();
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double a = 2.0 * M_PI * u2;
  spare_ = r * std::sin(a);
  has_spare_ = true;
  return r * std::cos(a);
}

uint64_t Rng::Below(uint64_t n) {
  IWM_CHECK(n > 0, "Rng::Below: range must be positive (got 0)");
  // Lemire's nearly-divisionless method.
  __uint128_t m = static_cast<__uint128_t>(NextU64()) * n;
  uint64_t low = static_cast<uint64_t>(m);
  if (low < n) {
    const uint64_t threshold = -n % n;
    while (low < threshold) {
      m = static_cast<__uint128_t>(NextU64()) * n;
      low = static_cast<uint64_t>(m);
    }
  }
  return static_cast<uint64_t>(m >> 64);
}

Rng::State Rng::GetState() const { return {seed_, stream_, s_, has_spare_, spare_}; }

void Rng::SetState(const State& st) {
  // xoshiro256** maps the all-zero state to itself: such a generator returns 0 forever and
  // every rejection loop over it (Below, Normal) never ends.
  IWM_CHECK(st.s[0] | st.s[1] | st.s[2] | st.s[3],
            "Rng state: the four xoshiro words are all zero (got a degenerate state, expected "
            "at least one non-zero word)");
  IWM_CHECK(!st.has_spare || std::isfinite(st.spare),
            "Rng state: the cached normal is not finite (got ", st.spare, ")");
  seed_ = st.seed;
  stream_ = st.stream;
  s_ = st.s;
  has_spare_ = st.has_spare;
  spare_ = st.spare;
}

std::string Rng::StateString() const {
  char buf[256];
  uint64_t spare_bits;
  static_assert(sizeof(spare_bits) == sizeof(spare_));
  __builtin_memcpy(&spare_bits, &spare_, sizeof spare_bits);
  std::snprintf(buf, sizeof buf, "%016lx:%016lx:%016lx:%016lx:%016lx:%016lx:%d:%016lx",
                (unsigned long)seed_, (unsigned long)stream_, (unsigned long)s_[0],
                (unsigned long)s_[1], (unsigned long)s_[2], (unsigned long)s_[3],
                has_spare_ ? 1 : 0, (unsigned long)spare_bits);
  return buf;
}

Rng Rng::FromStateString(const std::string& text) {
  unsigned long w[7];
  int spare_flag = 0;
  const int n = std::sscanf(text.c_str(), "%16lx:%16lx:%16lx:%16lx:%16lx:%16lx:%d:%16lx", &w[0],
                            &w[1], &w[2], &w[3], &w[4], &w[5], &spare_flag, &w[6]);
  IWM_CHECK(n == 8 && (spare_flag == 0 || spare_flag == 1),
            "Rng state: malformed state string (got '", text,
            "', expected 8 ':'-separated hex fields)");
  Rng r;
  State st{w[0], w[1], {w[2], w[3], w[4], w[5]}, spare_flag != 0, 0.0};
  uint64_t bits = w[6];
  __builtin_memcpy(&st.spare, &bits, sizeof bits);
  r.SetState(st);
  return r;
}

namespace {
uint64_t g_global_seed = 1;
}
uint64_t GlobalSeed() { return g_global_seed; }
void SetGlobalSeed(uint64_t seed) { g_global_seed = seed; }

}  // namespace iwm
