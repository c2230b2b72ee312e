// Fuzz-style variants of a valid input for the reader tests (issue 18): every prefix length on
// a coarse grid (plus the last bytes one by one), deterministic seeded bit flips, and the
// oversized-count variants each reader's test adds. Every variant must either load or throw
// iwm::Error: any other exception fails the test naming the variant, and a crash fails the
// whole test binary. Shared by tests/<layer>/*_fuzz_test.cpp; header-only, no state.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/rng.h"

namespace iwm::fuzz {

using Loader = std::function<void(const std::string& bytes)>;

struct Outcome {
  int loaded = 0;
  int errors = 0;
};

// Prefix lengths 0..n-1: about `steps` evenly spaced ones, plus the last 16 one by one.
inline std::vector<size_t> TruncationLengths(size_t n, size_t steps = 64) {
  std::vector<size_t> out;
  const size_t stride = n / steps + 1;
  for (size_t k = 0; k < n; k += stride) out.push_back(k);
  for (size_t k = n > 16 ? n - 16 : 0; k < n; ++k)
    if (out.empty() || k > out.back()) out.push_back(k);
  return out;
}

// bytes with `bits` bits flipped at positions drawn from rng.
inline std::string Flip(std::string bytes, Rng& rng, int bits) {
  if (bytes.empty()) return bytes;
  for (int b = 0; b < bits; ++b) {
    const size_t at = rng.Below(bytes.size());
    bytes[at] = static_cast<char>(bytes[at] ^ (1u << rng.Below(8)));
  }
  return bytes;
}

// Runs load(bytes): counts a load or an iwm::Error, fails the test on anything else.
inline void Expect(const Loader& load, const std::string& bytes, const std::string& label,
                   Outcome* out) {
  try {
    load(bytes);
    ++out->loaded;
  } catch (const Error&) {
    ++out->errors;
  } catch (const std::exception& e) {
    ADD_FAILURE() << label << ": threw a non-iwm exception: " << e.what();
  } catch (...) {
    ADD_FAILURE() << label << ": threw a non-exception";
  }
}

// The valid input loads; then every truncation and `flips` seeded variants of 1-4 flipped
// bits. Returns the counts (truncations and flips together).
inline Outcome Run(const Loader& load, const std::string& valid, int flips, uint64_t seed) {
  Outcome valid_out;
  Expect(load, valid, "the valid input", &valid_out);
  EXPECT_EQ(valid_out.loaded, 1) << "the valid input must load";
  Outcome out;
  for (size_t n : TruncationLengths(valid.size()))
    Expect(load, valid.substr(0, n), "prefix of " + std::to_string(n) + " bytes", &out);
  Rng rng(seed, 18);
  for (int i = 0; i < flips; ++i) {
    const int bits = 1 + static_cast<int>(rng.Below(4));
    Expect(load, Flip(valid, rng, bits), "flip variant " + std::to_string(i), &out);
  }
  return out;
}

// Expects load(bytes) to throw iwm::Error whose message contains `needle`.
inline void ExpectNamedError(const Loader& load, const std::string& bytes,
                             const std::string& needle, const std::string& label) {
  try {
    load(bytes);
    ADD_FAILURE() << label << ": loaded; expected an error containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << label << ": " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << label << ": threw a non-iwm exception: " << e.what();
  }
}

}  // namespace iwm::fuzz
