#include "agent/replay_buffer.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"

namespace iwm::agent {

ReplayBuffer::ReplayBuffer(int64_t capacity, int image_size, bool use_depth, int prop_dim,
                           int action_dim)
    : capacity_(capacity), S2_(image_size * image_size), P_(prop_dim), A_(action_dim),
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
  IWM_CHECK(!eligible_.empty(), "agent:update: the replay buffer holds no episode with ",
            H + 1, " entries yet (observe more steps first)");
  b->depth.resize(use_depth_ ? size_t(H + 1) * B * S2_ : 0);
  b->prop.resize(size_t(H + 1) * B * P_);
  b->action.resize(size_t(H) * B * A_);
  b->reward.resize(size_t(H) * B);
  b->term.resize(size_t(H) * B);
  const float inv = 1.0f / 65535.0f;
  if (rows < 0) rows = B - row0;
  IWM_CHECK(row0 >= 0 && row0 + rows <= B, "ReplayBuffer::Sample: rows [", row0, ", ",
            row0 + rows, ") outside a batch of ", B);
  for (int i = row0; i < row0 + rows; ++i) {
    const Episode& e = episodes_[eligible_[rng.Below(eligible_.size())]];
    const int64_t start = int64_t(rng.Below(e.slots.size() - H));
    for (int t = 0; t <= H; ++t) {
      const int64_t s = e.slots[start + t];
      const size_t row = size_t(t) * B + i;
      if (use_depth_) {
        const uint16_t* src = depth_.data() + size_t(s) * S2_;
        float* dst = b->depth.data() + row * S2_;
        for (int k = 0; k < S2_; ++k) dst[k] = float(src[k]) * inv - 0.5f;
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
    eps.push_back({{"id", e.id}, {"env", e.env},
                   {"slots", std::vector<int64_t>(e.slots.begin(), e.slots.end())}});
  }
  j["episodes"] = eps;
  return j;
}

void ReplayBuffer::Restore(const SafetensorsFile& f, const Json& j, const std::string& prefix) {
  IWM_CHECK(j.at("capacity").get<int64_t>() == capacity_, "iwm.agent.load: buffer capacity ",
            j.at("capacity").get<int64_t>(), " differs from the config's ", capacity_);
  auto copy = [&](const char* name, DType dt, std::vector<int64_t> shape, void* dst) {
    const TensorView& v = f.Get(prefix + "." + name, dt, shape);
    std::memcpy(dst, v.data, v.nbytes());
  };
  size_ = j.at("size");
  IWM_CHECK(size_ >= 0 && size_ <= capacity_, "iwm.agent.load: buffer size ", size_,
            " out of range (capacity ", capacity_, ")");
  const int64_t n = size_;
  if (use_depth_) copy("depth", DType::kU16, {n, S2_}, depth_.data());
  copy("prop", DType::kF32, {n, P_}, prop_.data());
  copy("action", DType::kF32, {n, A_}, action_.data());
  copy("reward", DType::kF32, {n}, reward_.data());
  copy("term", DType::kU8, {n}, term_.data());
  copy("slot_episode", DType::kI64, {n}, slot_episode_.data());
  head_ = j.at("head");
  total_added_ = j.at("total_added");
  next_episode_id_ = j.at("next_episode_id");
  env_episode_ = j.at("env_episode").get<std::vector<int64_t>>();
  episodes_.clear();
  for (const auto& e : j.at("episodes")) {
    Episode ep;
    ep.id = e.at("id");
    ep.env = e.at("env");
    for (int64_t s : e.at("slots")) {
      IWM_CHECK(s >= 0 && s < capacity_, "iwm.agent.load: buffer slot ", s, " out of range");
      ep.slots.push_back(s);
    }
    episodes_.push_back(std::move(ep));
  }
}

}  // namespace iwm::agent
