-- timeout: 300
-- lua/iwm/evaluation.lua at toy size (a blind tiny agent on an analytic peg): episodes
-- seeded by their own indices, so the rows repeat exactly and do not depend on which pool
-- ran them; the seeding calls it uses (env:set_seed, agent:set_act_seed) and bad input.
-- (The 1-rank against 2-rank check on the shipped specialist is ctest's
-- dist_evaluate_shards.)
local T = require("iwm.test")
local evaluation = require("iwm.evaluation")
local train = require("iwm.train")

if not (iwm.sim and iwm.agent) then
  T.case("evaluation", function() T.skip("built without sim or agent") end)
  return T.run()
end

local function tiny_agent()
  return iwm.agent.new{preset = "1M", use_depth = false, mlp_dim = 64, latent_dim = 32,
                       enc_dim = 32, num_samples = 32, num_elites = 8, num_pi_trajs = 4,
                       iterations = 2, batch_size = 16, seed_steps = 64, seed = 3, threads = 1}
end
local peg = iwm.sim.round_peg{clearance = 0.0005}

T.case("env:set_seed makes a reset a function of the seed", function()
  local pool = train.pool{assemblies = {peg}, envs_per_assembly = 3, seed = 7, camera = false}
  pool:env(1):set_seed(11, 4)
  pool:env(2):set_seed(11, 4)
  pool:env(3):set_seed(11, 5)
  local obs = pool:reset()
  local row = function(i) return table.move(obs, 24 * (i - 1) + 1, 24 * i, 1, {}) end
  T.eq(row(1), row(2), "the same seed and stream: the same scene")
  T.ok(table.concat(row(1), ",") ~= table.concat(row(3), ","), "another stream: another scene")
  T.fails(function() pool:env(1):set_seed(-1) end, "env:set_seed: seed and stream must be >= 0")
  T.fails(function() pool:env(1):set_seed("x") end, "env:set_seed: seed must be an integer")
  T.fails(function() pool:env(1):set_seed() end, "env:set_seed: wrong number of arguments")
end)

T.case("agent:set_act_seed restarts the planner's samples", function()
  local a = tiny_agent()
  local obs = {prop = {{0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 0, 0, 0, 0, 0, 0, 0, 0,
                        0, 0, 0, 0, 0, 0}}}
  a:set_act_seed(5, 2)
  local x = a:act(obs, {eval = true, first = {true}})
  a:set_act_seed(5, 2)
  local y = a:act(obs, {eval = true, first = {true}})
  T.eq(x, y)
  T.fails(function() a:set_act_seed(1, -2) end, "agent:set_act_seed: seed and stream must be >= 0")
  T.fails(function() a:set_act_seed() end, "agent:set_act_seed: wrong number of arguments")
end)

T.case("episodes are seeded by (assembly, episode): rows repeat, blocks are independent", function()
  local agent = tiny_agent()
  local run = function(episodes)
    return evaluation.run{agent = agent, assemblies = {peg}, episodes = episodes,
                          envs_per_assembly = 2, seed = 4, camera = false}
  end
  local a = run(3)
  T.eq(a.episodes, 3)
  T.eq(#a.rows, 3)
  for k, r in ipairs(a.rows) do
    T.eq(r[2], k, "episode index")
    T.ok(r[3] == 0 or r[3] == 1, "success flag")
    T.ok(r[6] ~= "", "an end reason")
  end
  -- Again, and a longer evaluation: its first three episodes are the same computations
  -- (block 2 of run(3) runs episode 4's env too and drops its row).
  T.eq(run(3).rows, a.rows, "repeatable")
  local b = run(4)
  for k = 1, 3 do T.eq(b.rows[k], a.rows[k], "episode " .. k) end
  local path = T.tmpdir() .. "/episodes.csv"
  evaluation.write_episodes(path, b.rows)
  local text = iwm.read_file(path)
  T.ok(text:find("^assembly,episode,success,return,final_height_m,end_reason,step_limit_steps\n"), text)
  T.eq(select(2, text:gsub("\n", "")), 5, "a header and four rows")
  T.fails(function() run(0) end, "evaluation.run: episodes must be in 1..")
  T.fails(function()
    evaluation.run{agent = agent, assemblies = {peg}, episodes = 1, envs_per_assembly = 0}
  end, "envs_per_assembly must be >= 1")
  T.fails(function() evaluation.run{agent = agent, assemblies = {peg}, episods = 1} end, "episods")
end)

T.run()
