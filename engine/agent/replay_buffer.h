// ReplayBuffer: a FIFO ring of transitions from many environments, interleaved, with slice
// sampling of horizon+1 consecutive entries of one episode (tdmpc2.md section 6).
// Entry 0 of an episode holds only its first observation; entry t >= 1 holds (o_t, a_{t-1},
// r_{t-1}, term_{t-1}). Capacity counts entries; the oldest entries are evicted first.
// Depth is stored as 16-bit codes of the scaled depth (code = round(65535 * clip01(
// (d - depth_min_m) / (depth_max_m - depth_min_m)))), the network input is code/65535 - 0.5,
// so training and acting see identical inputs. Memory per entry:
//   2*S*S (depth) + 4*(P + A + 1) + 1 (term) + 16 (episode id and slot index) bytes,
//   96x96, P=24, A=6: 18,573 bytes, 1M entries = 18.6 GB.
// Sampling: episodes with at least horizon+1 entries are drawn uniformly with replacement
// (running episodes included: only their complete windows can be drawn), then a start index
// uniformly in [0, len - (horizon+1)]. Seeded through the Rng passed in. Not thread-safe.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "agent/update.h"
#include "core/json.h"
#include "core/safetensors.h"

namespace iwm::agent {

// The network input of a stored depth code (acting and training both read depth through it).
inline float DepthCodeToInput(uint16_t code) { return float(code) * (1.0f / 65535.0f) - 0.5f; }

// An array whose pages are touched only when written (no value-initialisation), so a
// 1M-entry buffer costs memory only as it fills.
template <class T>
class LazyArray {
 public:
  void Allocate(size_t n) {
    data_.reset(n ? new T[n] : nullptr);
    n_ = n;
  }
  T* data() { return data_.get(); }
  const T* data() const { return data_.get(); }
  T& operator[](size_t i) { return data_[i]; }
  const T& operator[](size_t i) const { return data_[i]; }
  size_t size() const { return n_; }

 private:
  std::unique_ptr<T[]> data_;
  size_t n_ = 0;
};

class ReplayBuffer {
 public:
  ReplayBuffer(int64_t capacity, int image_size, bool use_depth, int prop_dim, int action_dim);

  // Appends one entry for env. first = true starts a new episode of that env (action,
  // reward and term are then ignored). depth_code: S*S codes (ignored when blind).
  void Add(int env, bool first, const uint16_t* depth_code, const float* prop, const float* action,
           float reward, float term);

  // Samples windows of H+1 entries into batch (time-major, depth as network input): the
  // batch holds batch_size windows, of which this call fills rows [row0, row0 + rows)
  // (rows < 0: all of them), so two buffers can share one batch. Throws if no episode has
  // H+1 entries yet.
  void Sample(int batch_size, int horizon, Rng& rng, UpdateBatch* batch, int row0 = 0,
              int rows = -1);
  bool CanSample(int horizon) const;

  int64_t size() const { return size_; }
  int64_t capacity() const { return capacity_; }
  int64_t num_episodes() const;  // episodes with at least one stored entry
  int64_t total_added() const { return total_added_; }
  static size_t BytesPerEntry(int image_size, bool use_depth, int prop_dim, int action_dim);

  // Checkpoint support: tensors named <prefix>.depth, <prefix>.prop, ... (views into this
  // buffer, valid while it lives) and a JSON record of the episode table.
  void AppendTensors(TensorMap* t, const std::string& prefix = "buffer") const;
  Json StateJson() const;
  // state: the StateJson record as read from a checkpoint; every value is validated against
  // the configuration and the ring's invariants (errors name the file and key). After a
  // throw the buffer is unusable (Agent::Load discards it).
  void Restore(const SafetensorsFile& f, const JsonFields& state,
               const std::string& prefix = "buffer");

 private:
  struct Episode {
    int64_t id = 0;
    int env = 0;
    std::deque<int64_t> slots;  // ring slots in time order
  };
  Episode* FindEpisode(int64_t id);

  int64_t capacity_;
  int S2_, P_, A_;
  bool use_depth_;
  LazyArray<uint16_t> depth_;
  LazyArray<float> prop_, action_, reward_;
  LazyArray<uint8_t> term_;
  LazyArray<int64_t> slot_episode_;  // episode id per slot (valid for slots < size_)
  int64_t head_ = 0, size_ = 0, total_added_ = 0, next_episode_id_ = 0;
  std::deque<Episode> episodes_;      // increasing id; empty ones dropped from the front
  std::vector<int64_t> env_episode_;  // current episode id per env (-1 none)
  std::vector<int64_t> eligible_;     // scratch
};

}  // namespace iwm::agent
