// nn::Gemm against a double-precision reference: every transpose combination, odd sizes,
// alpha/beta, leading dimensions larger than the rows, beta = 0 over NaN, k = 0, and (with
// the AVX-512 kernel) results bitwise independent of the thread count.
#include "nn/gemm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "core/rng.h"
#include "core/thread_pool.h"

using iwm::nn::Gemm;
using iwm::nn::Op;

namespace {

struct Case {
  Op oa, ob;
  int m, n, k;
  float alpha, beta;
  int pad;  // extra floats per row in every leading dimension
};

struct Data {
  std::vector<float> a, b, c;
  int lda, ldb, ldc;
};

Data Make(const Case& t, uint64_t seed) {
  iwm::Rng rng(seed);
  Data d;
  const int ar = t.oa == Op::kN ? t.m : t.k, ac = t.oa == Op::kN ? t.k : t.m;
  const int br = t.ob == Op::kN ? t.k : t.n, bc = t.ob == Op::kN ? t.n : t.k;
  d.lda = ac + t.pad;
  d.ldb = bc + t.pad;
  d.ldc = t.n + t.pad;
  d.a.resize(size_t(ar) * d.lda);
  d.b.resize(size_t(br) * d.ldb);
  d.c.resize(size_t(t.m) * d.ldc);
  for (auto& v : d.a) v = rng.UniformF() * 2 - 1;
  for (auto& v : d.b) v = rng.UniformF() * 2 - 1;
  for (auto& v : d.c) v = rng.UniformF() * 2 - 1;
  return d;
}

// Returns the largest error relative to sum |alpha a b| + |beta c| per element; also checks
// that the padding columns of C are untouched.
double MaxRelError(const Case& t, int threads) {
  Data d = Make(t, 7 + t.m * 31 + t.n * 17 + t.k);
  const std::vector<float> c0 = d.c;
  Gemm(t.oa, t.ob, t.m, t.n, t.k, t.alpha, d.a.data(), d.lda, d.b.data(), d.ldb, t.beta, d.c.data(),
       d.ldc, threads);
  double worst = 0.0;
  for (int i = 0; i < t.m; ++i) {
    for (int j = 0; j < t.n; ++j) {
      double s = 0.0, mag = 0.0;
      for (int p = 0; p < t.k; ++p) {
        const double av = t.oa == Op::kN ? d.a[size_t(i) * d.lda + p] : d.a[size_t(p) * d.lda + i];
        const double bv = t.ob == Op::kN ? d.b[size_t(p) * d.ldb + j] : d.b[size_t(j) * d.ldb + p];
        s += av * bv;
        mag += std::fabs(av * bv);
      }
      const double cold = c0[size_t(i) * d.ldc + j];
      const double ref = t.alpha * s + t.beta * cold;
      const double scale = std::fabs(t.alpha) * mag + std::fabs(t.beta * cold) + 1e-30;
      worst = std::max(worst, std::fabs(d.c[size_t(i) * d.ldc + j] - ref) / scale);
    }
    for (int j = t.n; j < d.ldc; ++j)
      EXPECT_EQ(d.c[size_t(i) * d.ldc + j], c0[size_t(i) * d.ldc + j]) << "padding written";
  }
  return worst;
}

const char* Name(Op o) { return o == Op::kN ? "N" : "T"; }

class GemmTest : public ::testing::Test {
 protected:
  void SetUp() override { iwm::SetGlobalThreads(2); }
};

TEST_F(GemmTest, MatchesDoubleReferenceOnOddShapes) {
  const int sizes[] = {1, 7, 13, 31, 33, 100, 257};
  const Op ops[] = {Op::kN, Op::kT};
  int cases = 0;
  for (Op oa : ops)
    for (Op ob : ops)
      for (int m : sizes)
        for (int n : sizes)
          for (int k : {1, 13, 100, 257}) {
            // Skip the most expensive corners of the reference, keep every edge kind.
            if (double(m) * n * k > 3e6) continue;
            const Case t{oa, ob, m, n, k, 1.0f, 0.0f, (m + n) % 3};
            const double e = MaxRelError(t, 2);
            ASSERT_LT(e, 1e-5) << Name(oa) << Name(ob) << " m=" << m << " n=" << n << " k=" << k;
            ++cases;
          }
  EXPECT_GT(cases, 500);
}

TEST_F(GemmTest, AlphaBetaAndStrides) {
  const Op ops[] = {Op::kN, Op::kT};
  for (Op oa : ops)
    for (Op ob : ops)
      for (float alpha : {1.0f, -0.5f, 2.0f})
        for (float beta : {0.0f, 1.0f, 0.25f}) {
          const Case t{oa, ob, 45, 70, 600, alpha, beta, 5};  // K over one 512 block
          EXPECT_LT(MaxRelError(t, 1), 1e-5) << Name(oa) << Name(ob) << alpha << " " << beta;
          EXPECT_LT(MaxRelError(t, 2), 1e-5) << Name(oa) << Name(ob) << alpha << " " << beta;
        }
}

TEST_F(GemmTest, LargeAgentShapes) {
  // The shapes of the agent's products (rows x 512 x K), checked on a subset of rows.
  for (int k : {24, 518, 2048}) {
    const Case t{Op::kN, Op::kT, 300, 512, k, 1.0f, 0.0f, 0};
    EXPECT_LT(MaxRelError(t, 2), 1e-5) << "k=" << k;
  }
  const Case dw{Op::kT, Op::kN, 96, 140, 1100, 1.0f, 1.0f, 0};  // dW += d^T a
  EXPECT_LT(MaxRelError(dw, 2), 1e-5);
}

TEST_F(GemmTest, BetaZeroIgnoresNanAndKZeroScales) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> a(6 * 5, 1.0f), b(5 * 4, 1.0f), c(6 * 4, nan);
  Gemm(Op::kN, Op::kN, 6, 4, 5, 1.0f, a.data(), 5, b.data(), 4, 0.0f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, 5.0f);
  Gemm(Op::kN, Op::kN, 6, 4, 0, 1.0f, a.data(), 5, b.data(), 4, 0.5f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, 2.5f);
  std::fill(c.begin(), c.end(), nan);
  Gemm(Op::kN, Op::kN, 6, 4, 0, 1.0f, a.data(), 5, b.data(), 4, 0.0f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, 0.0f);
}

TEST_F(GemmTest, BadArgumentsAreErrors) {
  std::vector<float> a(16), b(16), c(16);
  EXPECT_THROW(Gemm(Op::kN, Op::kN, 4, 4, 4, 1.0f, a.data(), 3, b.data(), 4, 0.0f, c.data(), 4),
               std::exception);
  EXPECT_THROW(Gemm(Op::kN, Op::kN, -1, 4, 4, 1.0f, a.data(), 4, b.data(), 4, 0.0f, c.data(), 4),
               std::exception);
}

TEST_F(GemmTest, BitwiseIndependentOfThreadCount) {
  if (!iwm::nn::GemmNative()) GTEST_SKIP() << "Eigen fallback: blocking depends on the split";
  const Op ops[] = {Op::kN, Op::kT};
  for (Op oa : ops)
    for (Op ob : ops)
      for (int m : {257, 64})
        for (int n : {512, 70}) {
          const Case t{oa, ob, m, n, 518, 1.0f, 0.5f, 3};
          Data d1 = Make(t, 99), d2 = Make(t, 99);
          Gemm(oa, ob, m, n, 518, 1.0f, d1.a.data(), d1.lda, d1.b.data(), d1.ldb, 0.5f, d1.c.data(),
               d1.ldc, 1);
          Gemm(oa, ob, m, n, 518, 1.0f, d2.a.data(), d2.lda, d2.b.data(), d2.ldb, 0.5f, d2.c.data(),
               d2.ldc, 2);
          ASSERT_EQ(0, std::memcmp(d1.c.data(), d2.c.data(), d1.c.size() * sizeof(float)))
              << Name(oa) << Name(ob) << " m=" << m << " n=" << n;
        }
}

}  // namespace
