-- timeout: 120
-- Planners from Lua: agent:act's Lua planner (called with agent.model, the latents and
-- {eval=, t0=}; its actions are the ones returned; bad returns are named errors), and the
-- registered planners by name (config, agent:configure, checkpoints, errors).
local T = require("iwm.test")

local function agent_and_env(extra)
  local c = {preset = "1M", action_dim = 2, prop_dim = 4, image_size = 40, num_channels = 8,
             enc_dim = 32, mlp_dim = 32, latent_dim = 16, batch_size = 8, num_samples = 32,
             num_elites = 8, num_pi_trajs = 4, iterations = 2, seed_steps = 1000,
             buffer_capacity = 400, threads = 1, seed = 3}
  for k, v in pairs(extra or {}) do c[k] = v end
  return iwm.agent.new(c), iwm.agent.point_mass{num_envs = 2, image_size = 40, episode_steps = 8,
                                                seed = 4}
end

T.case("a Lua planner plans with agent.model and its actions are used", function()
  local agent, env = agent_and_env()
  -- A little training, so that the reward head tells candidate actions apart.
  local obs = env:observation()
  agent:observe{obs = obs, first = true}
  for _ = 1, 30 do
    local a = agent:act(obs)
    local r = env:step(a)
    agent:observe{obs = r.next_obs, action = a, reward = r.reward}
    obs = env:observation()
  end
  agent:update(10)
  -- Greedy over a few fixed candidates by the model's predicted reward (model:rollout).
  local cands = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {0.5, -0.5}}
  local calls, seen = 0, {}
  local function greedy(model, z, info)
    calls = calls + 1
    seen = {model = model, z = z, info = info}
    local best, best_r = {}, {}
    for _, c in ipairs(cands) do
      local steps = {{}}
      for i = 1, #z do steps[1][i] = c end
      local r = model:rollout(z, steps).rewards[1]
      for i = 1, #z do
        if not best_r[i] or r[i] > best_r[i] then best_r[i], best[i] = r[i], c end
      end
    end
    return best, best_r
  end
  -- Used in seed steps too (env_steps 30 < seed_steps 1000, where agent:act is random).
  local acts = agent:act(obs, {planner = greedy})
  T.eq(calls, 1)
  T.eq(seen.info.eval, false)
  T.eq(seen.info.t0, {false, false})
  T.eq(#seen.z, 2)
  local z = agent.model:encode(obs)
  for i = 1, 2 do
    T.eq(#seen.z[i], 16)
    for j = 1, 16 do T.near(seen.z[i][j], z[i][j], 1e-6) end
  end
  local want = greedy(agent.model, z, {})
  T.eq(acts, want)
  local distinct = {}
  for _, c in ipairs(cands) do
    local steps = {{c, c}}
    distinct[#distinct + 1] = agent.model:rollout(z, steps).rewards[1][1]
  end
  T.ok(distinct[1] ~= distinct[2], "the trained reward head separates the candidates")
  -- Exactly the returned numbers (float32) come back, in eval too; first sets t0.
  local fixed = function(_, _, info)
    seen.info = info
    return {{0.25, -0.75}, {-0.5, 0.125}}
  end
  T.eq(agent:act(obs, {planner = fixed, eval = true, first = {true, false}}),
       {{0.25, -0.75}, {-0.5, 0.125}})
  T.eq(seen.info.eval, true)
  T.eq(seen.info.t0, {true, false})
  -- One observation: z and the action are flat tables.
  local one = {prop = obs.prop[1], depth = obs.depth:sub(1, 40 * 40 * 4)}
  local got = agent:act(one, {planner = function(_, z1)
    T.eq(type(z1[1]), "number")
    T.eq(#z1, 16)
    return {0.5, -1}
  end})
  T.eq(got, {0.5, -1})
end)

T.case("a Lua planner's bad return is a named error and the agent survives", function()
  local agent, env = agent_and_env()
  local obs = env:observation()
  local function act_with(ret)
    return function() agent:act(obs, {planner = function() return ret end}) end
  end
  T.fails(act_with("left"),
          "^agent:act: planner returned a string %(expected 2 tables of 2 numbers%)")
  T.fails(act_with(nil), "^agent:act: planner returned a nil")
  T.fails(act_with({{0, 0}}),
          "^agent:act: planner returned 1 actions %(expected 2 tables of 2 numbers%)")
  T.fails(act_with({{0, 0}, {0, 0, 0}}),
          "^agent:act: planner action%[2%] has 3 numbers %(expected 2%)")
  T.fails(act_with({{0, 0}, {0, "up"}}),
          "^agent:act: planner action%[2%]%[2%] must be a number %(got string%)")
  T.fails(act_with({{0, 0 / 0}, {0, 0}}), "^agent:act: planner action%[1%]%[2%] is not finite")
  T.fails(act_with({{0, 0}, {1.5, 0}}),
          "^agent:act: planner action%[2%]%[1%] is 1.5 %(expected a value in %[%-1, 1%]%)")
  T.fails(function() agent:act(obs, {planner = "cem"}) end,
          "^agent:act: planner must be a function %(got string; agent:configure{planner = name}")
  T.fails(function() agent:act(obs, {planner = function() error("no plan today") end}) end,
          "no plan today")
  T.fails(function() agent:act(obs, {plannr = function() end}) end, "unknown option 'plannr'")
  -- Closing the agent inside the planner does not pull it from under the call.
  local a2 = agent_and_env()
  T.eq(a2:act(obs, {planner = function() a2:close(); return {{0, 0}, {0, 0}} end}),
       {{0, 0}, {0, 0}})
  T.fails(function() a2:act(obs) end, "closed")
  -- Still usable after every error.
  local a = agent:act(obs)
  T.eq(#a, 2)
end)

T.case("registered planners by name: config, configure, checkpoints, errors", function()
  T.eq(iwm.agent.config().planner, "mppi")
  T.fails(function() agent_and_env{planner = "cme"} end,
          "option planner names no registered planner %(got 'cme', expected one of cem, mppi, "
          .. "policy, random%)")
  local agent, env = agent_and_env{seed_steps = 0}
  T.eq(agent:info().planner, "mppi")
  local obs = env:observation()
  for _, name in ipairs{"cem", "random", "policy", "mppi"} do
    agent:configure{planner = name}
    T.eq(agent:info().planner, name)
    local a = agent:act(obs)
    for i = 1, 2 do for j = 1, 2 do T.ok(math.abs(a[i][j]) <= 1, name) end end
    T.eq(#agent.planner:plan(agent.model:encode(obs)), 2)
  end
  T.fails(function() agent:configure{planner = "best"} end,
          "expected one of cem, mppi, policy, random")
  agent:configure{planner = "cem"}
  agent:act(obs)
  local dir = T.tmpdir() .. "/ckpt"
  agent:save(dir)
  local b = iwm.agent.load(dir)
  T.eq(b:info().planner, "cem")
  T.eq(b:info().config.planner, "cem")
  T.eq(b:act(obs), agent:act(obs))
end)

T.run()
