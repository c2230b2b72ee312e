#include "agent/config.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>

#include "agent/planner.h"
#include "core/error.h"
#include "nn/conv_stack.h"

namespace iwm::agent {

namespace {
// One table of (key -> reader/writer) keeps ToJson and FromJson in step.
template <class F>
void ForEachField(AgentConfig& c, F&& f) {
  f("action_dim", c.action_dim);
  f("prop_dim", c.prop_dim);
  f("use_depth", c.use_depth);
  f("image_size", c.image_size);
  f("depth_min_m", c.depth_min_m);
  f("depth_max_m", c.depth_max_m);
  f("shift_pad", c.shift_pad);
  f("obs_norm", c.obs_norm);
  f("obs_norm_clip", c.obs_norm_clip);
  f("preset", c.preset);
  f("num_channels", c.num_channels);
  f("enc_dim", c.enc_dim);
  f("mlp_dim", c.mlp_dim);
  f("latent_dim", c.latent_dim);
  f("num_q", c.num_q);
  f("simnorm_dim", c.simnorm_dim);
  f("dropout", c.dropout);
  f("dropout_in_eval", c.dropout_in_eval);
  f("num_bins", c.num_bins);
  f("vmin", c.vmin);
  f("vmax", c.vmax);
  f("batch_size", c.batch_size);
  f("horizon", c.horizon);
  f("lr", c.lr);
  f("enc_lr_scale", c.enc_lr_scale);
  f("grad_clip_norm", c.grad_clip_norm);
  f("rho", c.rho);
  f("tau", c.tau);
  f("consistency_coef", c.consistency_coef);
  f("reward_coef", c.reward_coef);
  f("value_coef", c.value_coef);
  f("termination_coef", c.termination_coef);
  f("entropy_coef", c.entropy_coef);
  f("log_std_min", c.log_std_min);
  f("log_std_max", c.log_std_max);
  f("discount", c.discount);
  f("episodic", c.episodic);
  f("buffer_capacity", c.buffer_capacity);
  f("seed_steps", c.seed_steps);
  f("prior_ratio", c.prior_ratio);
  f("prior_capacity", c.prior_capacity);
  f("bc_coef", c.bc_coef);
  f("bc_encoder", c.bc_encoder);
  f("mpc", c.mpc);
  f("eval_mpc", c.eval_mpc);
  f("iterations", c.iterations);
  f("num_samples", c.num_samples);
  f("num_elites", c.num_elites);
  f("num_pi_trajs", c.num_pi_trajs);
  f("min_std", c.min_std);
  f("max_std", c.max_std);
  f("temperature", c.temperature);
  f("planner", c.planner);
  f("seed", c.seed);
  f("threads", c.threads);
}
}  // namespace

int AgentConfig::ConvOutSize(int layer) const {
  int s = image_size;
  for (const nn::ConvSpec& c : nn::ConvStack::Encoder(1)) {
    s = (s - c.k) / c.s + 1;
    if (layer-- == 0) break;
  }
  return s;
}

int AgentConfig::DepthFeatureDim() const {
  const int s = ConvOutSize(3);
  return num_channels * s * s;
}

void AgentConfig::ApplyPreset(const std::string& name) {
  if (name == "1M") {
    enc_dim = 256;
    mlp_dim = 384;
    latent_dim = 128;
    num_q = 2;
  } else if (name == "5M") {
    enc_dim = 256;
    mlp_dim = 512;
    latent_dim = 512;
    num_q = 5;
  } else if (name == "cpu") {
    // The CPU training preset, chosen by measurement (docs/results.md): TD-MPC2's 1M sizes on
    // the paper's 96 x 96 depth image, standardised proprioception, behaviour cloning of prior
    // data through the encoder, and the policy prior acting (no MPPI) in training and
    // evaluation.
    ApplyPreset("1M");
    obs_norm = true;
    bc_coef = 1.0f;
    bc_encoder = true;
    mpc = false;
    eval_mpc = false;
  } else {
    Fail("iwm.agent: unknown preset (got '", name, "', expected '1M', '5M' or 'cpu')");
  }
  preset = name;
}

void AgentConfig::Validate() const {
  auto need = [](bool ok, const char* key, const std::string& what) {
    IWM_CHECK(ok, "iwm.agent: option ", key, " ", what);
  };
  // Upper bounds keep every size product inside int and size_t and every allocation
  // sensible; they are far above TD-MPC2's largest configurations.
  auto in = [&](int64_t v, int64_t lo, int64_t hi, const char* key) {
    need(v >= lo && v <= hi, key,
         "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
             std::to_string(v) + ")");
  };
  in(action_dim, 1, 64, "action_dim");
  in(prop_dim, 1, 256, "prop_dim");
  in(image_size, 1, 1024, "image_size");
  need(!use_depth || ConvOutSize(3) >= 1, "image_size",
       "is too small for the conv stack (expected >= 35)");
  need(std::isfinite(depth_min_m) && std::isfinite(depth_max_m) && depth_max_m > depth_min_m,
       "depth_max_m", "must exceed depth_min_m (both finite)");
  need(shift_pad >= 0 && shift_pad < image_size, "shift_pad", "must be in [0, image_size)");
  in(num_channels, 1, 1024, "num_channels");
  in(enc_dim, 1, 65536, "enc_dim");
  in(mlp_dim, 1, 65536, "mlp_dim");
  in(simnorm_dim, 1, 4096, "simnorm_dim");
  in(latent_dim, simnorm_dim, 65536, "latent_dim");
  need(latent_dim % simnorm_dim == 0, "latent_dim", "must be a multiple of simnorm_dim");
  need(!use_depth || DepthFeatureDim() % simnorm_dim == 0, "num_channels",
       "x conv output area must be a multiple of simnorm_dim");
  in(num_q, 2, 64, "num_q");
  need(dropout >= 0 && dropout < 1, "dropout", "must be in [0, 1)");
  in(num_bins, 2, 65536, "num_bins");
  need(std::isfinite(vmin) && std::isfinite(vmax) && vmax > vmin, "vmax",
       "must exceed vmin (both finite)");
  in(batch_size, 1, 65536, "batch_size");
  in(horizon, 1, 1000, "horizon");
  need(lr > 0 && std::isfinite(lr), "lr", "must be > 0");
  need(discount > 0 && discount <= 1, "discount", "must be in (0, 1]");
  in(buffer_capacity, horizon + 1, int64_t(1) << 32, "buffer_capacity");
  need(obs_norm_clip > 0, "obs_norm_clip", "must be > 0");
  need(prior_ratio >= 0 && prior_ratio <= 1, "prior_ratio", "must be in [0, 1]");
  need(bc_coef >= 0 && std::isfinite(bc_coef), "bc_coef", "must be >= 0");
  in(prior_capacity, horizon + 1, int64_t(1) << 32, "prior_capacity");
  in(seed_steps, 0, int64_t(1) << 53, "seed_steps");
  in(num_samples, 2, 1 << 20, "num_samples");
  need(num_elites >= 1 && num_elites <= num_samples, "num_elites", "must be in [1, num_samples]");
  need(num_pi_trajs >= 0 && num_pi_trajs < num_samples, "num_pi_trajs",
       "must be in [0, num_samples)");
  in(iterations, 1, 1000, "iterations");
  need(min_std > 0 && max_std >= min_std && std::isfinite(max_std), "min_std",
       "must be > 0 and <= max_std");
  need(temperature > 0 && std::isfinite(temperature), "temperature", "must be > 0");
  in(threads, 0, 256, "threads");
  const std::vector<std::string> planners = PlannerNames();
  need(std::find(planners.begin(), planners.end(), planner) != planners.end(), "planner",
       "names no registered planner (got '" + planner + "', expected one of " + PlannerNameList() +
           ")");
}

Json AgentConfig::ToJson() const {
  Json j = Json::object();
  AgentConfig copy = *this;
  ForEachField(copy, [&](const char* k, auto& v) { j[k] = v; });
  return j;
}

AgentConfig AgentConfig::FromJson(const Json& j) {
  IWM_CHECK(j.is_object(), "iwm.agent: config must be an object (got ", j.type_name(), ")");
  AgentConfig c;
  if (j.contains("preset")) {
    IWM_CHECK(j["preset"].is_string(), "iwm.agent: option preset must be a string");
    c.ApplyPreset(j["preset"].get<std::string>());
  }
  std::map<std::string, bool> known;
  ForEachField(c, [&](const char* k, auto& v) {
    known[k] = true;
    if (!j.contains(k)) return;
    const Json& x = j[k];
    using T = std::decay_t<decltype(v)>;
    if constexpr (std::is_same_v<T, bool>) {
      IWM_CHECK(x.is_boolean(), "iwm.agent: option ", k, " must be a boolean (got ", x.type_name(),
                ")");
      v = x.get<bool>();
    } else if constexpr (std::is_same_v<T, std::string>) {
      IWM_CHECK(x.is_string(), "iwm.agent: option ", k, " must be a string (got ", x.type_name(),
                ")");
      v = x.get<std::string>();
    } else if constexpr (std::is_integral_v<T>) {
      IWM_CHECK(x.is_number_integer() || (x.is_number_float() &&
                                          x.get<double>() == static_cast<int64_t>(x.get<double>())),
                "iwm.agent: option ", k, " must be an integer (got ", x.dump(), ")");
      v = static_cast<T>(x.get<double>());
    } else {
      IWM_CHECK(x.is_number(), "iwm.agent: option ", k, " must be a number (got ", x.type_name(),
                ")");
      v = x.get<T>();
    }
  });
  for (auto it = j.begin(); it != j.end(); ++it) {
    IWM_CHECK(known.count(it.key()), "iwm.agent: unknown option '", it.key(), "'");
  }
  c.Validate();
  return c;
}

}  // namespace iwm::agent
