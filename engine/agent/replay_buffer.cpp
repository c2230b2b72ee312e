#include "agent/replay_buffer.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"

namespace iwm::agent {

ReplayBuffer::ReplayBuffer(int64_t capacity, int image_size, bool use_depth, int prop_dim,
                           int action_dim)
    : capacity_(capacity),
      S2_(image_size * image_size),
      P_(prop_dim),
      A_(action_dim),
      use_depth_(use_depth) {
  IWM_CHECK(capacity >= 2, "iwm.agent: buffer_capacity must be >= 2 (got ", capacity, ")");
  // Reserve only: pages are touched when written, so a large capacity costs nothing up front.
  if (use_depth_) depth_.Allocate(size_t(capacity) * S2_);
  prop_.Allocate(size_t(capacity) * P_);
  action_.Allocate(size_t(capacity) * A_);
  reward_.Allocate(capacity);
  term_.Allocate(capacity);
  slot_episode_.Allocate(capacity);
}

size_t ReplayBuffer::BytesPerEntry(int s, bool use_depth, int p, int a) {
  return (use_depth ? 2 * size_t(s) * s : 0) + 4 * size_t(p + a + 1) + 1 + 16;
}

ReplayBuffer::Episode* ReplayBuffer::FindEpisode(int64_t id) {
  if (episodes_.empty() || id < episodes_.front().id) return nullptr;
  // Ids are increasing but not contiguous after removals: binary search.
  auto it = std::lower_bound(episodes_.begin(), episodes_.end(), id,
                             [](const Episode& e, int64_t v) { return e.id < v; });
  return it != episodes_.end() && it->id == id ? &*it : nullptr;
}

int64_t ReplayBuffer::num_episodes() const {
  int64_t n = 0;
  for (const auto& e : episodes_) n += e.slots.empty() ? 0 : 1;
  return n;
}

void ReplayBuffer::Add(int env, bool first, const uint16_t* depth, const float* prop,
                       const float* action, float reward, float term) {
  IWM_CHECK(env >= 0, "agent:observe: env index must be >= 0 (got ", env, ")");
  if (env >= static_cast<int>(env_episode_.size())) env_episode_.resize(env + 1, -1);
  if (!first && env_episode_[env] < 0) first = true;  // no episode open: start one
  // Evict the oldest entry if full.
  const int64_t slot = head_;
  if (size_ == capacity_) {
    Episode* e = FindEpisode(slot_episode_[slot]);
    if (e && !e->slots.empty() && e->slots.front() == slot) e->slots.pop_front();
    while (!episodes_.empty() && episodes_.front().slots.empty() &&
           env_episode_[episodes_.front().env] != episodes_.front().id)
      episodes_.pop_front();
  }
  if (first) {
    Episode e;
    e.id = next_episode_id_++;
    e.env = env;
    episodes_.push_back(std::move(e));
    env_episode_[env] = episodes_.back().id;
  }
  Episode* ep = FindEpisode(env_episode_[env]);
  IWM_CHECK(ep != nullptr, "ReplayBuffer: internal error, episode of env ", env, " lost");
  if (use_depth_) std::copy(depth, depth + S2_, depth_.data() + size_t(slot) * S2_);
  std::copy(prop, prop + P_, prop_.data() + size_t(slot) * P_);
  if (first) {
    std::fill(action_.data() + size_t(slot) * A_, action_.data() + size_t(slot + 1) * A_, NAN);
    reward_[slot] = NAN;
    term_[slot] = 0;
  } else {
    std::copy(action, action + A_, action_.data() + size_t(slot) * A_);
    reward_[slot] = reward;
    term_[slot] = term > 0.5f ? 1 : 0;
  }
  slot_episode_[slot] = ep->id;
  ep->slots.push_back(slot);
  head_ = (head_ + 1) % capacity_;
  size_ = std::min(size_ + 1, capacity_);
  ++total_added_;
}

bool ReplayBuffer::CanSample(int horizon) const {
  for (const auto& e : episodes_)
    if (int64_t(e.slots.size()) >= horizon + 1) return true;
  return false;
}

void ReplayBuffer::Sample(int B, int H, Rng& rng, UpdateBatch* b, int row0, int rows) {
  eligible_.clear();
  for (size_t i = 0; i < episodes_.size(); ++i)
    if (int64_t(episodes_[i].slots.size()) >= H + 1) eligible_.push_back(int64_t(i));
  IWM_CHECK(!eligible_.empty(), "agent:update: the replay buffer holds no episode with ", H + 1,
            " entries yet (observe more steps first)");
  b->depth.resize(use_depth_ ? size_t(H + 1) * B * S2_ : 0);
  b->prop.resize(size_t(H + 1) * B * P_);
  b->action.resize(size_t(H) * B * A_);
  b->reward.resize(size_t(H) * B);
  b->term.resize(size_t(H) * B);
  if (rows < 0) rows = B - row0;
  IWM_CHECK(row0 >= 0 && row0 + rows <= B, "ReplayBuffer::Sample: rows [", row0, ", ", row0 + rows,
            ") outside a batch of ", B);
  for (int i = row0; i < row0 + rows; ++i) {
    const Episode& e = episodes_[eligible_[rng.Below(eligible_.size())]];
    const int64_t start = int64_t(rng.Below(e.slots.size() - H));
    for (int t = 0; t <= H; ++t) {
      const int64_t s = e.slots[start + t];
      const size_t row = size_t(t) * B + i;
      if (use_depth_) {
        const uint16_t* src = depth_.data() + size_t(s) * S2_;
        float* dst = b->depth.data() + row * S2_;
        for (int k = 0; k < S2_; ++k) dst[k] = DepthCodeToInput(src[k]);
      }
      std::copy_n(prop_.data() + size_t(s) * P_, P_, b->prop.data() + row * P_);
      if (t >= 1) {
        const size_t r = size_t(t - 1) * B + i;
        std::copy_n(action_.data() + size_t(s) * A_, A_, b->action.data() + r * A_);
        b->reward[r] = reward_[s];
        b->term[r] = term_[s];
      }
    }
  }
}

void ReplayBuffer::AppendTensors(TensorMap* t, const std::string& prefix) const {
  const int64_t n = size_;
  if (use_depth_) (*t)[prefix + ".depth"] = {DType::kU16, {n, S2_}, depth_.data()};
  (*t)[prefix + ".prop"] = {DType::kF32, {n, P_}, prop_.data()};
  (*t)[prefix + ".action"] = {DType::kF32, {n, A_}, action_.data()};
  (*t)[prefix + ".reward"] = {DType::kF32, {n}, reward_.data()};
  (*t)[prefix + ".term"] = {DType::kU8, {n}, term_.data()};
  (*t)[prefix + ".slot_episode"] = {DType::kI64, {n}, slot_episode_.data()};
}

Json ReplayBuffer::StateJson() const {
  Json j;
  j["capacity"] = capacity_;
  j["head"] = head_;
  j["size"] = size_;
  j["total_added"] = total_added_;
  j["next_episode_id"] = next_episode_id_;
  j["env_episode"] = env_episode_;
  Json eps = Json::array();
  for (const auto& e : episodes_) {
    // Slots of an episode are consecutive in ring order except across interleaving, so
    // store them explicitly.
    eps.push_back({{"id", e.id},
                   {"env", e.env},
                   {"slots", std::vector<int64_t>(e.slots.begin(), e.slots.end())}});
  }
  j["episodes"] = eps;
  return j;
}

void ReplayBuffer::Restore(const SafetensorsFile& f, const JsonFields& j,
                           const std::string& prefix) {
  // Every value is checked against the configuration and the ring's invariants before it is
  // used: head = total_added mod capacity, size = min(total_added, capacity), each listed
  // slot inside the stored entries, owned by one episode and tagged with its id.
  const int64_t cap = j.Int("capacity", 1, INT64_MAX);
  if (cap != capacity_)
    j.Fail("capacity", "differs from the config (got ", cap, ", expected ", capacity_, ")");
  const int64_t size = j.Int("size", 0, capacity_);
  const int64_t total = j.Int("total_added", size, int64_t(1) << 53);
  if (size != std::min(total, capacity_))
    j.Fail("size", "disagrees with total_added (got ", size, ", expected ",
           std::min(total, capacity_), ")");
  const int64_t head = j.Int("head", 0, capacity_ - 1);
  if (head != total % capacity_)
    j.Fail("head", "disagrees with total_added (got ", head, ", expected ", total % capacity_, ")");
  const int64_t next_id = j.Int("next_episode_id", 0, int64_t(1) << 53);
  std::vector<int64_t> env_episode = j.IntArray("env_episode", -1, next_id - 1);
  if (env_episode.size() > 65536) j.Fail("env_episode", "lists more than 65536 envs");
  auto copy = [&](const char* name, DType dt, std::vector<int64_t> shape, void* dst) {
    const TensorView& v = f.Get(prefix + "." + name, dt, shape);
    std::memcpy(dst, v.data, v.nbytes());
  };
  if (use_depth_) copy("depth", DType::kU16, {size, S2_}, depth_.data());
  copy("prop", DType::kF32, {size, P_}, prop_.data());
  copy("action", DType::kF32, {size, A_}, action_.data());
  copy("reward", DType::kF32, {size}, reward_.data());
  copy("term", DType::kU8, {size}, term_.data());
  copy("slot_episode", DType::kI64, {size}, slot_episode_.data());
  auto bad_tensor = [&](const char* name, int64_t i, const std::string& what) {
    Fail(j.who(), ": '", f.path(), "' tensor '", prefix, ".", name, "' entry ", i, " ", what);
  };
  for (int64_t i = 0; i < size * P_; ++i)
    if (!std::isfinite(prop_[i])) bad_tensor("prop", i / P_, "is not finite");
  for (int64_t i = 0; i < size * A_; ++i)
    if (std::isinf(action_[i])) bad_tensor("action", i / A_, "is infinite");
  for (int64_t i = 0; i < size; ++i) {
    if (std::isinf(reward_[i])) bad_tensor("reward", i, "is infinite");
    if (term_[i] > 1) bad_tensor("term", i, "is not 0 or 1");
  }
  const Json& list = j.At("episodes");
  if (!list.is_array()) j.Fail("episodes", "must be an array (got ", list.type_name(), ")");
  std::vector<uint8_t> taken(size_t(size), 0);
  std::deque<Episode> episodes;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string where = "episodes[" + std::to_string(k + 1) + "]";
    const JsonFields e(list[k], j.who(), j.file(), j.prefix() + where + ".");
    Episode ep;
    ep.id = e.Int("id", episodes.empty() ? 0 : episodes.back().id + 1, next_id - 1);
    ep.env = int(e.Int("env", 0, int64_t(env_episode.size()) - 1));
    for (int64_t s : e.IntArray("slots", 0, size - 1)) {
      if (taken[s]) e.Fail("slots", "lists slot ", s, " twice or beside another episode");
      if (slot_episode_[s] != ep.id)
        e.Fail("slots", "lists slot ", s, " of episode ", slot_episode_[s], " (expected ", ep.id,
               ")");
      taken[s] = 1;
      ep.slots.push_back(s);
    }
    episodes.push_back(std::move(ep));
  }
  size_ = size;
  head_ = head;
  total_added_ = total;
  next_episode_id_ = next_id;
  env_episode_ = std::move(env_episode);
  episodes_ = std::move(episodes);
  for (size_t env = 0; env < env_episode_.size(); ++env)
    if (env_episode_[env] >= 0 && !FindEpisode(env_episode_[env]))
      j.Fail("env_episode", "names episode ", env_episode_[env], " of env ", env + 1,
             ", which the episode table does not hold");
}

}  // namespace iwm::agent
