-- timeout: 900
-- Learning happens on the real task: generated assembly 00001 (Franka, SDF contact, noisy
-- 24-D observation), blind TD-MPC2 (1M sizes) with the recipe's levers (observation
-- normalisation, 16 observed-expert episodes in the prior buffer, behaviour cloning through
-- the encoder), evaluated from the hardest reset. The trained agent must insert where the
-- same agent untrained never does; a learner whose cloning or encoder training is broken
-- stays near the untrained rate (checked by hand with this seed and 300 updates, 2026-12-23:
-- trained 0.75; bc_coef = 0 -> 0.00; bc_encoder = false -> 0.10; untrained 0.00). Fixed
-- seeds and 2 threads, so the figures repeat exactly.
local T = require("iwm.test")
local train = require("iwm.train")
local recipe = require("iwm.recipe")

local function make_agent()
  return iwm.agent.new{preset = "1M", use_depth = false, obs_norm = true, bc_coef = 1,
                       mpc = false, eval_mpc = false, seed_steps = 0, buffer_capacity = 20000,
                       threads = 2, seed = 3}
end

T.case("imitation + world model: 16 expert episodes and 300 updates insert from the hardest reset", function()
  if not (iwm.sim and iwm.agent and iwm.assets) then T.skip("built without sim, agent or assets") end
  local set = iwm.assets.default_set({"00001"})
  local agent = make_agent()
  local pool, layout = train.pool{assemblies = set, envs_per_assembly = 4, seed = 1, camera = false}
  local r = recipe.expert_rollouts{pool = pool, layout = layout, agent = agent, episodes = 4,
                                   prior = true, expert = recipe.experts.observed(pool)}
  T.eq(r.episodes, 16)
  T.ok(r.successes >= 15, "the observed expert inserts (" .. r.successes .. "/16)")
  T.eq(agent:info().prior_size, 16 * 129 + 4, "16 episodes of 128 transitions and first entries, and the 4 next episodes' first entries")
  local st = agent:update(300)
  T.ok(st.bc_loss < 0.06, "the policy clones the expert (bc_loss " .. st.bc_loss .. ")")
  local epool, elayout = train.pool{assemblies = set, envs_per_assembly = 10, seed = 77, camera = false}
  local trained = train.evaluate{pool = epool, layout = elayout, agent = agent, episodes = 20}
  local untrained = train.evaluate{pool = epool, layout = elayout, agent = make_agent(), episodes = 20}
  print(string.format("success from the hardest reset: trained %.2f, untrained %.2f",
                      trained.success_rate, untrained.success_rate))
  T.ok(trained.success_rate >= 0.6, "trained agent inserts (" .. trained.success_rate .. ")")
  T.ok(untrained.success_rate <= 0.1, "untrained agent does not (" .. untrained.success_rate .. ")")
end)

T.case("the shipped specialist (models/specialist-00001) inserts from the hardest reset", function()
  if not (iwm.sim and iwm.agent and iwm.assets and iwm.render) then
    T.skip("built without sim, agent, assets or render")
  end
  -- The Done-when check of docs/results.md, in the suite: any change to the simulator, the
  -- renderer or the agent that breaks the shipped policy fails here.
  local dir = iwm.root .. "/models/specialist-00001"
  local agent = iwm.agent.load(dir)
  local meta = recipe.checkpoint_meta(dir, agent)
  T.eq(meta.camera, "default")
  T.eq(meta.image_size, agent:info().config.image_size)
  local set = iwm.assets.default_set({"00001"})
  local pool, layout = train.pool{assemblies = set, envs_per_assembly = 10, seed = 1,
                                  camera = meta.camera, image_size = meta.image_size}
  local e = train.evaluate{pool = pool, layout = layout, agent = agent, episodes = 20}
  print(string.format("shipped specialist: %d/%d", math.floor(e.success_rate * e.episodes + 0.5), e.episodes))
  T.ok(e.success_rate >= 0.8, "at least 16 of 20 (got " .. e.success_rate .. ")")
end)

T.run()
