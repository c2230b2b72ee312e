#include "dist/dist.h"

#include <mpi.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "core/error.h"
#include "core/half.h"

namespace iwm::dist {
namespace {

bool g_started = false;  // Init ran (whether or not it started MPI)
bool g_active = false;   // MPI_Init succeeded and MPI_Finalize has not run
int g_rank = 0, g_size = 1;
size_t g_bucket_bytes = size_t{4} << 20;

// Environment variables by which a launcher tells a process it is a rank: Open MPI's
// mpirun (OMPI_COMM_WORLD_*), PMIx (srun --mpi=pmix, prun) and PMI-1/2 (srun, hydra).
bool LaunchedByMpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(v) != nullptr) return true;
  return false;
}

void Check(int rc, const char* fname) {
  if (rc == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, text, &len);
  Fail(fname, ": MPI error on rank ", g_rank, " of ", g_size, ": ", std::string(text, len));
}

void CheckRoot(int root, const char* fname) {
  IWM_CHECK(root >= 0 && root < g_size, fname, ": root must be a rank (got ", root,
            ", expected 0..", g_size - 1, ")");
}

template <class T>
void AllreduceImpl(T* data, size_t n, ReduceOp op, MPI_Datatype type) {
  IWM_CHECK(data != nullptr || n == 0, "iwm.dist.allreduce: null data");
  if (g_size == 1) return;  // the sum and the mean of one rank are its own data
  const size_t bucket = std::max<size_t>(1, g_bucket_bytes / sizeof(T));
  for (size_t i = 0; i < n; i += bucket) {
    const int count = static_cast<int>(std::min(bucket, n - i));
    Check(MPI_Allreduce(MPI_IN_PLACE, data + i, count, type, MPI_SUM, MPI_COMM_WORLD),
          "iwm.dist.allreduce");
  }
  if (op == ReduceOp::kMean) {
    const T s = static_cast<T>(g_size);
    for (size_t i = 0; i < n; ++i) data[i] /= s;
  }
}

// MPI's reduction for float16 values carried as 16-bit words: the float32 sum of each pair,
// rounded to half (round to nearest even).
void HalfSum(void* in, void* inout, int* len, MPI_Datatype*) {
  AddHalves(static_cast<const uint16_t*>(in), static_cast<uint16_t*>(inout),
            static_cast<size_t>(*len));
}

MPI_Op HalfSumOp() {
  static MPI_Op op = MPI_OP_NULL;
  if (op == MPI_OP_NULL) Check(MPI_Op_create(&HalfSum, 1, &op), "iwm.dist.allreduce (float16)");
  return op;
}

}  // namespace

ReduceOp ParseReduceOp(const std::string& name, const char* fname) {
  if (name == "sum") return ReduceOp::kSum;
  if (name == "mean") return ReduceOp::kMean;
  Fail(fname, ": unknown reduction '", name, "' (expected sum or mean)");
}

void Init() {
  if (g_started) return;
  g_started = true;
  if (!LaunchedByMpi()) return;
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (!initialized) {
    int provided = 0;
    const int rc = MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    if (rc != MPI_SUCCESS) Fail("iwm.dist: MPI_Init failed (error ", rc, ")");
  }
  g_active = true;
  // Errors come back as return codes (then iwm::Error), never MPI's default abort.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  Check(MPI_Comm_rank(MPI_COMM_WORLD, &g_rank), "iwm.dist.rank");
  Check(MPI_Comm_size(MPI_COMM_WORLD, &g_size), "iwm.dist.size");
  std::atexit(Finalize);
}

bool Active() { return g_active; }
int Rank() { return g_rank; }
int Size() { return g_size; }

std::string Describe() {
  if (!g_active) return "single rank (no MPI)";
  char host[MPI_MAX_PROCESSOR_NAME];
  int len = 0;
  MPI_Get_processor_name(host, &len);
  int major = 0, minor = 0;
  MPI_Get_version(&major, &minor);
  return detail::Concat("rank ", g_rank, " of ", g_size, " (MPI ", major, ".", minor, ", host ",
                        std::string(host, len), ")");
}

void Barrier() {
  if (g_size == 1) return;
  Check(MPI_Barrier(MPI_COMM_WORLD), "iwm.dist.barrier");
}

void Allreduce(float* data, size_t n, ReduceOp op) { AllreduceImpl(data, n, op, MPI_FLOAT); }
void Allreduce(double* data, size_t n, ReduceOp op) { AllreduceImpl(data, n, op, MPI_DOUBLE); }

void AllreduceHalf(float* data, size_t n, ReduceOp op) {
  IWM_CHECK(data != nullptr || n == 0, "iwm.dist.allreduce: null data");
  if (g_size == 1) return;
  float amax = 0.0f;
  bool finite = true;
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(data[i]))
      finite = false;
    else
      amax = std::max(amax, std::fabs(data[i]));
  }
  // The largest magnitude of all ranks, and whether any rank holds a NaN or an infinity.
  float probe[2] = {amax, finite ? 0.0f : 1.0f};
  Check(MPI_Allreduce(MPI_IN_PLACE, probe, 2, MPI_FLOAT, MPI_MAX, MPI_COMM_WORLD),
        "iwm.dist.allreduce");
  if (probe[1] != 0.0f) return AllreduceImpl(data, n, op, MPI_FLOAT);
  if (probe[0] == 0.0f) return;  // all zeros: the sum is zero, so is the mean
  // 2^k with size * amax * 2^k <= 2^15, k within +-120 so that 2^k and 2^-k are normal floats
  // (gradients below 2^-105 are then lost to half's range, as any below 2^-24 of the scale).
  const int k = std::clamp(
      static_cast<int>(std::floor(std::log2(32768.0 / (double(probe[0]) * g_size)))), -120, 120);
  const float scale = std::ldexp(1.0f, k), unscale = std::ldexp(1.0f, -k);
  static std::vector<uint16_t> words;  // the bucket as float16 (main thread only)
  const size_t bucket = std::max<size_t>(1, g_bucket_bytes / sizeof(uint16_t));
  words.resize(std::min(bucket, n));
  const float mean = op == ReduceOp::kMean ? 1.0f / static_cast<float>(g_size) : 1.0f;
  for (size_t i = 0; i < n; i += bucket) {
    const size_t count = std::min(bucket, n - i);
    FloatsToHalves(data + i, scale, words.data(), count);
    Check(MPI_Allreduce(MPI_IN_PLACE, words.data(), static_cast<int>(count), MPI_UINT16_T,
                        HalfSumOp(), MPI_COMM_WORLD),
          "iwm.dist.allreduce");
    HalvesToFloats(words.data(), unscale * mean, data + i, count);
  }
}

void Broadcast(void* data, size_t bytes, int root) {
  CheckRoot(root, "iwm.dist.broadcast");
  IWM_CHECK(data != nullptr || bytes == 0, "iwm.dist.broadcast: null data");
  if (g_size == 1) return;
  auto* p = static_cast<char*>(data);
  const size_t bucket = std::max<size_t>(64, g_bucket_bytes);
  for (size_t i = 0; i < bytes; i += bucket) {
    const int count = static_cast<int>(std::min(bucket, bytes - i));
    Check(MPI_Bcast(p + i, count, MPI_BYTE, root, MPI_COMM_WORLD), "iwm.dist.broadcast");
  }
}

std::string BroadcastBlob(const std::string& blob, int root) {
  CheckRoot(root, "iwm.dist.broadcast");
  if (g_size == 1) return blob;
  uint64_t len = blob.size();
  Check(MPI_Bcast(&len, 1, MPI_UINT64_T, root, MPI_COMM_WORLD), "iwm.dist.broadcast");
  std::string out = g_rank == root ? blob : std::string(len, '\0');
  Broadcast(out.data(), out.size(), root);
  return out;
}

std::vector<std::string> Gather(const std::string& blob, int root) {
  CheckRoot(root, "iwm.dist.gather");
  if (g_size == 1) return {blob};
  // Every rank learns every length, so the size check below fails on all ranks alike.
  std::vector<int64_t> lens(g_size);
  const int64_t mine = static_cast<int64_t>(blob.size());
  Check(MPI_Allgather(&mine, 1, MPI_INT64_T, lens.data(), 1, MPI_INT64_T, MPI_COMM_WORLD),
        "iwm.dist.gather");
  int64_t total = 0;
  for (int64_t l : lens) total += l;
  IWM_CHECK(total <= INT_MAX, "iwm.dist.gather: ", total,
            " bytes in all (expected at most 2 GiB per gather)");
  std::vector<int> counts(g_size), displs(g_size);
  for (int r = 0, off = 0; r < g_size; ++r) {
    counts[r] = static_cast<int>(lens[r]);
    displs[r] = off;
    off += counts[r];
  }
  std::string all(g_rank == root ? static_cast<size_t>(total) : 0, '\0');
  Check(MPI_Gatherv(blob.data(), static_cast<int>(mine), MPI_BYTE, all.data(), counts.data(),
                    displs.data(), MPI_BYTE, root, MPI_COMM_WORLD),
        "iwm.dist.gather");
  std::vector<std::string> out;
  if (g_rank != root) return out;
  for (int r = 0; r < g_size; ++r) out.push_back(all.substr(displs[r], counts[r]));
  return out;
}

void CheckSame(int64_t value, const char* fname, const char* what) {
  if (g_size == 1) return;
  int64_t v[2] = {value, -value};
  Check(MPI_Allreduce(MPI_IN_PLACE, v, 2, MPI_INT64_T, MPI_MAX, MPI_COMM_WORLD), fname);
  IWM_CHECK(v[0] == -v[1], fname, ": ", what, " differs between ranks (from ", -v[1], " to ", v[0],
            "; rank ", g_rank, " has ", value, ")");
}

size_t BucketBytes() { return g_bucket_bytes; }
void SetBucketBytes(size_t bytes) {
  IWM_CHECK(bytes >= 64, "iwm.dist.set_bucket_bytes: bucket must be >= 64 bytes (got ", bytes, ")");
  IWM_CHECK(bytes <= (size_t{1} << 30), "iwm.dist.set_bucket_bytes: bucket must be <= 1 GiB (got ",
            bytes, ")");
  g_bucket_bytes = bytes;
}

void Abort(int code, const std::string& message) {
  std::fprintf(stderr, "iwm: rank %d of %d: %s\n", g_rank, g_size, message.c_str());
  std::fflush(nullptr);
  if (g_active && g_size > 1) MPI_Abort(MPI_COMM_WORLD, code == 0 ? 1 : code);
  std::exit(code);
}

void Finalize() {
  if (!g_active) return;
  g_active = false;
  // Output still buffered after MPI_Finalize may never reach mpirun (stdout is a pipe there,
  // fully buffered, and exit flushes it only after the atexit handlers): flush it first.
  std::fflush(nullptr);
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

}  // namespace iwm::dist
