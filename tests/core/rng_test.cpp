#include "core/rng.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <vector>

#include "core/error.h"

namespace iwm {
namespace {

std::vector<uint64_t> Draw(Rng r, int n) {
  std::vector<uint64_t> v;
  for (int i = 0; i < n; ++i) v.push_back(r.NextU64());
  return v;
}

TEST(Rng, SameSeedSameStream) {
  EXPECT_EQ(Draw(Rng(42), 100), Draw(Rng(42), 100));
  EXPECT_EQ(Draw(Rng(42, 7), 100), Draw(Rng(42, 7), 100));
}

TEST(Rng, DifferentSeedsAndStreamsDiffer) {
  EXPECT_NE(Draw(Rng(42), 10), Draw(Rng(43), 10));
  EXPECT_NE(Draw(Rng(42, 0), 10), Draw(Rng(42, 1), 10));
}

// Pinned values, so a change of algorithm (and so of every stored experiment and checkpoint
// RNG state) fails here instead of passing silently.
TEST(Rng, StableAcrossBuilds) {
  Rng a(1);
  EXPECT_EQ(a.NextU64(), 0x2b6e140e62ded0ffull);
  EXPECT_EQ(a.NextU64(), 0x1d65b7a5a19ad9faull);
  EXPECT_EQ(Rng(1).Split(7).NextU64(), 0x7076e27d66f9bcbfull);
}

TEST(Rng, SplitIsDeterministicAndDoesNotAdvanceParent) {
  Rng parent(5);
  Rng c1 = parent.Split(3);
  Rng c2 = parent.Split(3);
  EXPECT_EQ(Draw(c1, 50), Draw(c2, 50));
  EXPECT_EQ(Draw(parent, 5), Draw(Rng(5), 5));
}

TEST(Rng, SplitStreamsAreIndependent) {
  // Children with different ids, grandchildren, and the parent itself: no shared prefix
  // and low correlation between streams.
  Rng parent(11);
  std::vector<Rng> streams = {parent, parent.Split(0), parent.Split(1), parent.Split(0).Split(0),
                              parent.Split(1).Split(0)};
  std::set<uint64_t> firsts;
  for (auto& s : streams) firsts.insert(Rng(s).NextU64());
  EXPECT_EQ(firsts.size(), streams.size());
  const int n = 20000;
  for (size_t a = 0; a < streams.size(); ++a) {
    for (size_t b = a + 1; b < streams.size(); ++b) {
      Rng x = streams[a], y = streams[b];
      double sxy = 0;
      for (int i = 0; i < n; ++i) sxy += (x.Uniform() - 0.5) * (y.Uniform() - 0.5);
      const double corr = sxy / n / (1.0 / 12.0);
      EXPECT_LT(std::abs(corr), 0.05) << "streams " << a << " and " << b;
    }
  }
}

TEST(Rng, UniformAndNormalMoments) {
  Rng r(3);
  const int n = 200000;
  double su = 0, su2 = 0, sn = 0, sn2 = 0;
  for (int i = 0; i < n; ++i) {
    const double u = r.Uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    su += u;
    su2 += u * u;
    const double z = r.Normal();
    sn += z;
    sn2 += z * z;
  }
  EXPECT_NEAR(su / n, 0.5, 0.005);
  EXPECT_NEAR(su2 / n - 0.25, 1.0 / 12.0, 0.003);
  EXPECT_NEAR(sn / n, 0.0, 0.01);
  EXPECT_NEAR(sn2 / n, 1.0, 0.02);
}

TEST(Rng, BelowIsUniformAndInRange) {
  Rng r(9);
  std::vector<int> counts(7, 0);
  for (int i = 0; i < 70000; ++i) {
    const uint64_t k = r.Below(7);
    ASSERT_LT(k, 7u);
    counts[k]++;
  }
  for (int c : counts) EXPECT_NEAR(c, 10000, 400);
  EXPECT_THROW(r.Below(0), Error);
}

TEST(Rng, StateRoundTrip) {
  Rng r(77, 4);
  r.Normal();  // leaves a cached spare normal
  const std::string s = r.StateString();
  Rng q = Rng::FromStateString(s);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(r.Normal(), q.Normal());
  EXPECT_EQ(r.NextU64(), q.NextU64());
  EXPECT_THROW(Rng::FromStateString("nonsense"), Error);
}

}  // namespace
}  // namespace iwm
