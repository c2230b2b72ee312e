// Ranks and collectives over MPI (Open MPI): the only code of the engine that includes
// mpi.h. A process started by an MPI launcher (mpirun, or srun --mpi=pmix; seen from the
// launcher's environment variables) is one rank of a job; any other process is rank 0 of
// a job of size 1 that never touches MPI, so a plain `iwm` behaves exactly as without this
// layer, and every collective is then a no-op (or a copy).
// Collectives are called from the main thread only (MPI_THREAD_FUNNELED), by every rank,
// in the same order. MPI errors are returned (MPI_ERRORS_RETURN), not fatal: they become
// iwm::Error naming the collective and MPI's own message. Arguments are checked before
// any communication (the same checks pass or fail on every rank), so bad input is an
// error and never a rank left waiting. A rank that fails must call Abort, which ends the
// whole job (MPI_Abort) instead of leaving the others waiting in a collective.
// Large allreduces run in buckets of BucketBytes() (default 4 MiB): a bounded message
// size, counts far below MPI's int limit, and the unit a future overlap would pipeline.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace iwm::dist {

enum class ReduceOp { kSum, kMean };
// "sum" or "mean"; anything else is an error naming fname.
ReduceOp ParseReduceOp(const std::string& name, const char* fname);

// Starts MPI if the process was started by a launcher (idempotent; later calls do
// nothing). Registers Finalize at exit. Called when the Lua module opens, i.e. at start.
void Init();
// True while MPI is initialised (launched and not yet finalised).
bool Active();
int Rank();
int Size();
// A short description: "rank 1 of 4 (Open MPI v4.1.4, host vm)" or "single rank (no MPI)".
std::string Describe();

void Barrier();
// In place over all ranks: every rank ends with the sum (or the mean) of every rank's
// data. n must be the same on every rank.
void Allreduce(float* data, size_t n, ReduceOp op);
void Allreduce(double* data, size_t n, ReduceOp op);
// The same for float32 data sent as IEEE float16: half the bytes on the wire, each value and
// each partial sum rounded to 11 significant bits. One small allreduce first finds the
// largest |value| of all ranks, and every value is scaled by the same power of two (exact)
// so that the sum of all ranks stays below 2^15 (half's range ends at 65504), then the
// buckets are reduced with a float16 sum and scaled back (kMean divides by the rank count
// after). Values smaller than 2^-24 of the scale are lost (flushed to zero); data with a
// NaN or an infinity go through the float32 path unchanged. Every rank ends with the same
// bits (the sum is commutative; the hash checks of data-parallel training watch it). With
// one rank the data are left as they are.
void AllreduceHalf(float* data, size_t n, ReduceOp op);
// Root's bytes to every rank (in buckets). bytes must be the same on every rank.
void Broadcast(void* data, size_t bytes, int root);
// Root's blob to every rank, whatever length the others passed.
std::string BroadcastBlob(const std::string& blob, int root);
// Every rank's blob, in rank order, at root; an empty vector elsewhere.
std::vector<std::string> Gather(const std::string& blob, int root);

// Fails on every rank alike, naming fname and what, unless value is the same on every
// rank (one small allreduce): for arguments that must agree, such as a reduction's length.
void CheckSame(int64_t value, const char* fname, const char* what);

// Bucket size of Allreduce and Broadcast in bytes (>= 64; rounded down to whole elements).
size_t BucketBytes();
void SetBucketBytes(size_t bytes);

// Writes "iwm: rank R of N: <message>" to stderr and ends the job with exit code `code`
// (MPI_Abort when Size() > 1; std::exit otherwise).
[[noreturn]] void Abort(int code, const std::string& message);
// MPI_Finalize if MPI is active (idempotent). Registered with atexit by Init.
void Finalize();

}  // namespace iwm::dist
