// dist collectives against serial sums computed locally: every rank can compute what every
// other rank holds (the data are a function of rank and index), so each rank checks the
// reduced result against its own serial sum. Run as a single rank (no launcher: every
// collective is the identity) and under `mpirun -np 2` (tests/dist/CMakeLists.txt). Uses
// EXPECT only around collectives, so a failing rank still joins every later collective.
#include "dist/dist.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"

namespace iwm::dist {
namespace {

// Exactly representable in float32 and summed exactly for any rank count here.
float Value(int rank, size_t i) { return static_cast<float>((rank + 1) * 0.5 + (i % 1000)); }

template <class T>
std::vector<T> Filled(int rank, size_t n) {
  std::vector<T> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<T>(Value(rank, i));
  return v;
}

template <class T>
std::vector<T> SerialSum(size_t n) {
  std::vector<T> s(n, T(0));
  for (int r = 0; r < Size(); ++r)
    for (size_t i = 0; i < n; ++i) s[i] += static_cast<T>(Value(r, i));
  return s;
}

class BucketGuard {
 public:
  explicit BucketGuard(size_t bytes) : saved_(BucketBytes()) { SetBucketBytes(bytes); }
  ~BucketGuard() { SetBucketBytes(saved_); }

 private:
  size_t saved_;
};

TEST(Dist, RankAndSizeMatchTheLauncher) {
  EXPECT_GE(Rank(), 0);
  EXPECT_LT(Rank(), Size());
  if (const char* n = std::getenv("OMPI_COMM_WORLD_SIZE")) {
    EXPECT_EQ(Size(), std::atoi(n));
    EXPECT_EQ(Rank(), std::atoi(std::getenv("OMPI_COMM_WORLD_RANK")));
    EXPECT_TRUE(Active());
  } else if (std::getenv("PMIX_RANK") == nullptr && std::getenv("PMI_RANK") == nullptr) {
    EXPECT_EQ(Size(), 1);
    EXPECT_FALSE(Active()) << "a process not started by a launcher never touches MPI";
  }
  Barrier();
}

TEST(Dist, AllreduceSumFloat32OverManyBuckets) {
  BucketGuard small(1024);  // 256 floats a bucket: 40 buckets and a partial one
  const size_t n = 256 * 40 + 17;
  auto v = Filled<float>(Rank(), n);
  Allreduce(v.data(), n, ReduceOp::kSum);
  EXPECT_EQ(v, SerialSum<float>(n));
}

TEST(Dist, AllreduceMeanFloat64) {
  BucketGuard small(800);
  const size_t n = 1000 + 3;
  auto v = Filled<double>(Rank(), n);
  Allreduce(v.data(), n, ReduceOp::kMean);
  auto want = SerialSum<double>(n);
  for (auto& w : want) w /= Size();
  EXPECT_EQ(v, want);
}

TEST(Dist, AllreduceLargerThanTheDefaultBucket) {
  ASSERT_EQ(BucketBytes(), size_t{4} << 20);
  const size_t n = (size_t{10} << 20) / sizeof(float) + 5;  // 10 MiB: three buckets
  auto v = Filled<float>(Rank(), n);
  Allreduce(v.data(), n, ReduceOp::kMean);
  const auto sum = SerialSum<float>(n);
  size_t wrong = 0;
  for (size_t i = 0; i < n; ++i) wrong += v[i] != sum[i] / static_cast<float>(Size());
  EXPECT_EQ(wrong, 0u);
}

// A value of rank r at index i with magnitudes over six decades, so the common scale matters.
float Spread(int rank, size_t i) {
  return static_cast<float>(std::sin(0.37 * double(i) + rank) * std::pow(10.0, double(i % 7) - 4));
}

TEST(Dist, AllreduceHalfIsNearTheSumAndTheSameOnEveryRank) {
  BucketGuard small(512);  // 256 halves a bucket
  const size_t n = 256 * 5 + 3;
  std::vector<float> v(n), want(n, 0.0f), size(n, 0.0f);
  for (size_t i = 0; i < n; ++i) v[i] = Spread(Rank(), i);
  const std::vector<float> mine = v;
  for (int r = 0; r < Size(); ++r)
    for (size_t i = 0; i < n; ++i) {
      want[i] += Spread(r, i) / static_cast<float>(Size());
      size[i] += std::fabs(Spread(r, i)) / static_cast<float>(Size());
    }
  AllreduceHalf(v.data(), n, ReduceOp::kMean);
  if (Size() == 1) {
    EXPECT_EQ(v, mine) << "one rank: the data are left as they are";
  } else {
    // Each value and each partial sum is rounded to 11 significant bits (relative 2^-11 of
    // the operands, so of the mean of the |values| when they cancel); the common scale puts
    // the largest sum near 2^15, so the smallest values (1e-4 of the largest) keep their bits.
    size_t bad = 0;
    for (size_t i = 0; i < n; ++i) bad += std::fabs(v[i] - want[i]) > 2e-3f * size[i] + 1e-9f;
    EXPECT_EQ(bad, 0u);
    size_t exact = 0;
    for (size_t i = 0; i < n; ++i) exact += v[i] == want[i];
    EXPECT_LT(exact, n) << "float16 rounding leaves some values not exact";
  }
  // Every rank holds the same bits.
  uint64_t h = 1469598103934665603ull;
  for (float x : v) {
    uint32_t w;
    std::memcpy(&w, &x, sizeof w);
    h = (h ^ w) * 1099511628211ull;
  }
  EXPECT_NO_THROW(CheckSame(static_cast<int64_t>(h), "test", "the float16 result"));
  // Tiny and huge magnitudes keep a finite, normal scale.
  for (float m : {1e-38f, 3e30f}) {
    std::vector<float> t(16, m);
    AllreduceHalf(t.data(), t.size(), ReduceOp::kMean);
    for (float x : t) EXPECT_TRUE(std::isfinite(x)) << m;
    if (Size() > 1 && m > 1) {
      EXPECT_NEAR(t[0], m, m * 1e-3f);
    }
  }
  // Zeros stay zeros; a NaN goes through the float32 path (and stays a NaN).
  std::vector<float> z(10, 0.0f);
  AllreduceHalf(z.data(), z.size(), ReduceOp::kSum);
  EXPECT_EQ(z, std::vector<float>(10, 0.0f));
  std::vector<float> q(10, 1.0f);
  if (Rank() == 0) q[3] = std::nanf("");
  AllreduceHalf(q.data(), q.size(), ReduceOp::kSum);
  EXPECT_TRUE(std::isnan(q[3]));
  EXPECT_EQ(q[4], static_cast<float>(Size()));
}

TEST(Dist, BroadcastBytesAndBlobs) {
  const int root = Size() - 1;
  BucketGuard small(64);
  std::vector<char> bytes(1000, static_cast<char>('a' + Rank()));
  Broadcast(bytes.data(), bytes.size(), root);
  EXPECT_EQ(std::string(bytes.begin(), bytes.end()), std::string(1000, 'a' + root));
  const std::string mine = Rank() == root ? std::string(5000, 'z') : std::string("short");
  EXPECT_EQ(BroadcastBlob(mine, root), std::string(5000, 'z'));
}

TEST(Dist, GatherBlobsOfDifferentLengthsInRankOrder) {
  const std::string mine(static_cast<size_t>(Rank()) * 3 + 1, static_cast<char>('a' + Rank()));
  const auto all = Gather(mine, 0);
  if (Rank() == 0) {
    ASSERT_EQ(static_cast<int>(all.size()), Size());
    for (int r = 0; r < Size(); ++r)
      EXPECT_EQ(all[r], std::string(static_cast<size_t>(r) * 3 + 1, 'a' + r));
  } else {
    EXPECT_TRUE(all.empty());
  }
  Gather("", Size() - 1);  // empty blobs are fine
}

TEST(Dist, BadArgumentsFailOnEveryRankBeforeAnyMessage) {
  double x = 1;
  try {
    Broadcast(&x, sizeof x, Size());
    ADD_FAILURE() << "root out of range accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("iwm.dist.broadcast: root must be a rank (got "),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(Gather("x", -1), Error);
  EXPECT_THROW(SetBucketBytes(8), Error);
  try {
    ParseReduceOp("max", "iwm.dist.allreduce");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "iwm.dist.allreduce: unknown reduction 'max' (expected sum or mean)");
  }
  // Lengths that differ between ranks fail on every rank alike.
  if (Size() > 1) {
    EXPECT_THROW(CheckSame(Rank(), "iwm.dist.allreduce", "the array size"), Error);
  }
  EXPECT_NO_THROW(CheckSame(7, "iwm.dist.allreduce", "the array size"));
  Barrier();
}

}  // namespace
}  // namespace iwm::dist

int main(int argc, char** argv) {
  iwm::dist::Init();
  ::testing::InitGoogleTest(&argc, argv);
  const int failed = RUN_ALL_TESTS();
  // Every rank's verdict: the job fails if any rank failed.
  double any = failed;
  iwm::dist::Allreduce(&any, 1, iwm::dist::ReduceOp::kSum);
  if (iwm::dist::Rank() == 0 && any != 0 && failed == 0)
    std::fprintf(stderr, "dist_test: another rank failed\n");
  return any != 0 ? 1 : 0;
}
