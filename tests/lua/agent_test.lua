-- timeout: 120
-- iwm.agent from Lua: construction, the act/observe/update loop on the built-in point-mass
-- env, the model and planner handles, save/load continuity, and bad-input errors.
local T = require("iwm.test")

local function tiny(extra)
  local c = {preset = "1M", action_dim = 2, prop_dim = 4, image_size = 40, num_channels = 8,
             enc_dim = 32, mlp_dim = 32, latent_dim = 16, batch_size = 8, num_samples = 32,
             num_elites = 8, num_pi_trajs = 4, iterations = 2, seed_steps = 20,
             buffer_capacity = 400, threads = 1, seed = 5}
  for k, v in pairs(extra or {}) do c[k] = v end
  return c
end

-- Runs `steps` vector steps of act / step / observe; returns the last actions.
local function run(agent, env, steps)
  local obs = env:observation()
  local acts
  for _ = 1, steps do
    acts = agent:act(obs)
    local r = env:step(acts)
    agent:observe{obs = r.next_obs, action = acts, reward = r.reward}
    obs = env:observation()
    local resets = {}
    for i, d in ipairs(r.done) do if d then resets[#resets + 1] = i end end
    if #resets > 0 then
      -- first entries of the new episodes (the whole batch is re-sent for simplicity,
      -- marked first only where an episode started)
      local first = {}
      for i = 1, #r.done do first[i] = r.done[i] end
      local sel_prop, envs = {}, {}
      for _, i in ipairs(resets) do sel_prop[#sel_prop + 1] = obs.prop[i]; envs[#envs + 1] = i end
      local S2 = 40 * 40
      local parts = {}
      for _, i in ipairs(resets) do parts[#parts + 1] = obs.depth:sub((i - 1) * S2 * 4 + 1, i * S2 * 4) end
      agent:observe{obs = {prop = sel_prop, depth = table.concat(parts)}, first = true, envs = envs}
    end
  end
  return acts
end

local function begin(agent, env)
  agent:observe{obs = env:observation(), first = true}
end

T.case("new, info and strict options", function()
  local a = iwm.agent.new(tiny())
  local info = a:info()
  T.eq(info.config.latent_dim, 16)
  T.ok(info.params > 10000, "parameter count")
  T.eq(a.model:num_params(), info.params)
  T.fails(function() iwm.agent.new(tiny{latnt_dim = 3}) end, "unknown option 'latnt_dim'")
  T.fails(function() iwm.agent.new(tiny{preset = "9M"}) end, "unknown preset")
  local c5 = iwm.agent.config("5M")
  T.eq(c5.latent_dim, 512)
  T.eq(iwm.agent.new{action_dim = 6}.model:num_params(), 6061834)
end)

T.case("point_mass sizes are bounded before allocation", function()
  local t0 = iwm.clock()
  T.fails(function() iwm.agent.point_mass{image_size = 100000} end,
          "iwm.agent.point_mass: image_size must be in 1..512 %(got 100000%)")
  T.fails(function() iwm.agent.point_mass{num_envs = 0} end, "num_envs must be in 1..1024")
  T.fails(function() iwm.agent.point_mass{episode_steps = -1} end, "episode_steps must be in")
  T.ok(iwm.clock() - t0 < 1.0, "refused at once")
end)

T.case("act / observe / update loop", function()
  local a = iwm.agent.new(tiny())
  local env = iwm.agent.point_mass{num_envs = 3, image_size = 40, episode_steps = 8}
  begin(a, env)
  local acts = run(a, env, 12)
  T.eq(#acts, 3)
  for _, v in ipairs(acts) do
    T.eq(#v, 2)
    T.ok(math.abs(v[1]) <= 1 and math.abs(v[2]) <= 1)
  end
  local s = a:update(3)
  for _, k in ipairs{"consistency_loss", "reward_loss", "value_loss", "pi_loss", "grad_norm"} do
    T.ok(s[k] == s[k] and math.abs(s[k]) < 1e6, k .. " finite")
  end
  T.eq(s.updates, 3)
  T.eq(a:info().env_steps, 36)
end)

T.case("model encode / rollout and planner handles", function()
  local a = iwm.agent.new(tiny())
  local env = iwm.agent.point_mass{num_envs = 2, image_size = 40}
  local z = a.model:encode(env:observation())
  T.eq(#z, 2)
  T.eq(#z[1], 16)
  local sum = 0
  for i = 1, 8 do sum = sum + z[1][i] end
  T.near(sum, 1.0, 1e-5)  -- SimNorm: each group of 8 is a simplex
  local ro = a.model:rollout(z, {{{0.5, 0}, {0, 0.5}}, {{1, 1}, {-1, -1}}})
  T.eq(#ro.latents, 3)
  T.eq(#ro.rewards, 2)
  T.eq(#ro.rewards[1], 2)
  local acts = a.planner:plan(z, {eval = true})
  T.eq(#acts, 2)
  T.fails(function() a.model:rollout(z, {{{1, 2, 3}}}) end, "actions%[1%]")
end)

T.case("save / load continues identically", function()
  local dir = T.tmpdir() .. "/agent_lua_ckpt"
  local a = iwm.agent.new(tiny())
  local env = iwm.agent.point_mass{num_envs = 2, image_size = 40, episode_steps = 8, seed = 3}
  begin(a, env)
  run(a, env, 15)
  a:update(2)
  a:save(dir)
  local b = iwm.agent.load(dir)
  T.eq(b:info().env_steps, a:info().env_steps)
  T.eq(b:info().updates, 2)
  local sa, sb = a:update(2), b:update(2)
  T.eq(sa.total_loss, sb.total_loss)
  T.eq(sa.pi_loss, sb.pi_loss)
  local obs = env:observation()
  T.eq(a:act(obs), b:act(obs))
  T.fails(function() iwm.agent.load(dir .. "/nope") end, "nope")
end)

T.case("bad input gives named errors", function()
  local a = iwm.agent.new(tiny())
  local env = iwm.agent.point_mass{num_envs = 1, image_size = 40}
  local obs = env:observation()
  T.fails(function() a:act({prop = {{1, 2, 3}}, depth = obs.depth}) end, "obs.prop%[1%] has 3 numbers")
  T.fails(function() a:act({prop = obs.prop}) end, "obs.depth is missing")
  T.fails(function() a:act(obs, {evil = true}) end, "evil")
  T.fails(function()
    a:observe{obs = obs, action = {{0 / 0, 0}}, reward = {1}}
  end, "must be finite")
  T.fails(function() a:update(-1) end, "n must be")
  T.fails(function() a:update(1) end, "replay buffer holds no episode")
  local model, planner = a.model, a.planner
  T.ok(model:num_params() > 0)
  a:close()
  T.fails(function() a:info() end, "closed")
  -- Issue 18.7: the model and planner handles kept a closed agent alive and working.
  T.fails(function() model:num_params() end, "agent.model:num_params: the agent was closed")
  T.fails(function() model:encode(obs) end, "agent.model:encode: the agent was closed")
  T.fails(function() planner:plan({{0, 0}}) end, "the agent was closed")
  T.fails(function() return a.model end, "closed")
  -- An open agent's parts keep it: the agent's userdata is their user value.
  local m2 = iwm.agent.new(tiny()).model
  collectgarbage("collect")
  collectgarbage("collect")
  T.ok(m2:num_params() > 0, "the model handle still reaches its agent")
end)

-- Issue 18.5: latent_dim = -8 crashed, 0 was accepted; every size has a named range.
T.case("sizes out of range are named errors", function()
  T.fails(function() iwm.agent.new{use_depth = false, latent_dim = -8} end,
          "option latent_dim must be in %[8, 65536%] %(got %-8%)")
  T.fails(function() iwm.agent.new{use_depth = false, latent_dim = 0} end, "option latent_dim must be in")
  T.fails(function() iwm.agent.new{use_depth = false, image_size = 100000} end, "option image_size must be in")
  T.fails(function() iwm.agent.new{use_depth = false, mlp_dim = -1} end, "option mlp_dim must be in")
  T.fails(function() iwm.agent.new{use_depth = false, buffer_capacity = 1e15} end,
          "option buffer_capacity must be in")
end)

-- Issue 18.7: agent:save("") wrote into "/"; a save replaces its folder as a whole, so
-- folders it cannot replace are refused before anything is written.
T.case("save refuses folders it cannot replace as a whole, keeps a user's files", function()
  local a = iwm.agent.new(tiny())
  T.fails(function() a:save("") end, "agent:save: empty folder name")
  T.fails(function() a:save("/") end, "agent:save: '/' cannot be replaced as a whole")
  T.fails(function() a:save(".") end, "cannot be replaced as a whole")
  local dir = T.tmpdir()
  os.execute("mkdir -p '" .. dir .. "/data'")
  iwm.write_file(dir .. "/notes.txt", "keep me")
  T.fails(function() a:save(dir) end, "holds a folder 'data' that is not part of a checkpoint")
  os.execute("rmdir '" .. dir .. "/data'")
  a:save(dir, {files = {["extra.json"] = "{}"}})
  T.eq(iwm.read_file(dir .. "/notes.txt"), "keep me", "a user's file is carried into the new save")
  T.ok(iwm.read_file(dir .. "/manifest.json"):find("extra.json"), "files are in the same commit")
  a:save(dir)
  T.ok(not io.open(dir .. "/extra.json"), "a file of the previous save is not carried")
  T.fails(function() a:save(dir, {files = {["agent.json"] = "{}"}}) end, "cannot be written beside")
  T.fails(function() a:save(dir, {files = {["../x"] = "{}"}}) end, "cannot be written beside")
  T.fails(function() a:save(dir, {files = {x = 1}}) end, "files must map file names to strings")
  T.fails(function() iwm.agent.load("") end, "iwm.agent.load: empty folder name")
  T.fails(function() iwm.agent.load(dir .. "/nothing") end, "holds no checkpoint")
  -- A flipped byte is caught by the manifest before anything is read.
  local bytes = iwm.read_file(dir .. "/model.safetensors")
  local i = #bytes - 10
  iwm.write_file(dir .. "/model.safetensors", bytes:sub(1, i - 1) .. string.char((bytes:byte(i) + 1) % 256) .. bytes:sub(i + 1))
  T.fails(function() iwm.agent.load(dir) end, "model.safetensors' does not match its manifest hash")
end)

T.run()
