-- timeout: 180
-- What the agent sees: invalid depth means one thing end to end (the camera's 0, as a D435
-- writes it, and NaN both read as no return), the running observation normalisation, the
-- prior-data buffer (RLPD-style symmetric sampling) and weights-only checkpoints.
local T = require("iwm.test")

local function tiny(extra)
  local c = {preset = "1M", action_dim = 6, prop_dim = 24, use_depth = false, enc_dim = 32,
             mlp_dim = 32, latent_dim = 16, batch_size = 8, num_samples = 32, num_elites = 8,
             num_pi_trajs = 4, iterations = 2, seed_steps = 0, buffer_capacity = 2000,
             threads = 1, seed = 5}
  for k, v in pairs(extra or {}) do c[k] = v end
  return c
end

-- A seeded generator for the test's data (math.random's xoshiro, reseeded per case).
local function make_rng(seed)
  math.randomseed(seed)
  return {
    uniform = function(_, lo, hi) return lo + (hi - lo) * math.random() end,
    normal = function()
      local u1, u2 = 1 - math.random(), math.random()
      return math.sqrt(-2 * math.log(u1)) * math.cos(2 * math.pi * u2)
    end,
  }
end

-- Latents (a table of rows, or one flat row) equal within tol?
local function close(a, b, tol)
  local worst = 0
  if type(a[1]) == "number" then a, b = {a}, {b} end
  for i = 1, #a do
    for k = 1, #a[i] do worst = math.max(worst, math.abs(a[i][k] - b[i][k])) end
  end
  return worst <= tol, worst
end

T.case("invalid depth (the camera's 0 with noise on, or NaN) reads as no return", function()
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local pool = iwm.sim.pool{assemblies = {peg}, seed = 4}
  local cam = iwm.render.camera{mount = "default", noise = {random_dropout = 0.2}, width = 48,
                                height = 48}
  pool:set_camera(cam)
  local prop = pool:reset()
  local d = pool:depth():totable()
  local zeros = 0
  for _, v in ipairs(d) do if v == 0 then zeros = zeros + 1 end end
  T.ok(zeros > 100, "the noisy camera wrote invalid (0) pixels (" .. zeros .. ")")
  local agent = iwm.agent.new(tiny{use_depth = true, image_size = 48, num_channels = 8})
  local function enc(depth) return agent.model:encode{prop = prop, depth = iwm.array(depth, {1, 48 * 48})} end
  local as_nan, as_far, as_near = {}, {}, {}
  for i, v in ipairs(d) do
    as_nan[i] = v == 0 and 0 / 0 or v
    as_far[i] = v == 0 and 1.0 or v      -- depth_max_m: no return
    as_near[i] = v == 0 and 0.03 or v    -- the camera's near plane
  end
  local z0 = enc(d)
  T.eq(z0, enc(as_nan), "0 and NaN are the same invalid value")
  T.eq(z0, enc(as_far), "invalid reads as no return (depth_max_m)")
  T.ok(not close(z0, enc(as_near), 1e-6), "invalid does not read as the nearest depth")
  T.fails(function() iwm.render.camera{invalid_depth = 0.5} end, "invalid_depth must be 0")
end)

-- n random proprioception rows, each dimension with its own offset and scale.
local function rows(rng, n, scale, offset)
  local out = {}
  for i = 1, n do
    local r = {}
    for k = 1, 24 do r[k] = offset[k] + scale[k] * rng:normal() end
    out[i] = r
  end
  return out
end

T.case("obs_norm: running statistics make the encoder blind to each dimension's units", function()
  local rng = make_rng(3)
  local unit, zero, scale, offset = {}, {}, {}, {}
  for k = 1, 24 do
    unit[k], zero[k] = 1, 0
    scale[k] = 10 ^ (k % 4 - 1)     -- 0.1 .. 100: units differing by 1000x
    offset[k] = 0.5 * k
  end
  local base = rows(rng, 400, unit, zero)
  local function affine(list)
    local out = {}
    for i, r in ipairs(list) do
      local q = {}
      for k = 1, 24 do q[k] = offset[k] + scale[k] * r[k] end
      out[i] = q
    end
    return out
  end
  local a = iwm.agent.new(tiny{obs_norm = true})
  local b = iwm.agent.new(tiny{obs_norm = true})
  a:observe{obs = {prop = base}, first = (function() local f = {} for i = 1, 400 do f[i] = true end return f end)()}
  b:observe{obs = {prop = affine(base)}, first = (function() local f = {} for i = 1, 400 do f[i] = true end return f end)()}
  local st = b:info().obs_stats
  T.eq(st.count, 400)
  local probe = rows(rng, 5, unit, zero)
  local ok, worst = close(a.model:encode{prop = probe}, b.model:encode{prop = affine(probe)}, 2e-3)
  T.ok(ok, "the same latents whatever the units (worst difference " .. worst .. ")")
  -- Without normalisation the units matter.
  local c = iwm.agent.new(tiny())
  local d = iwm.agent.new(tiny())
  T.ok(not close(c.model:encode{prop = probe}, d.model:encode{prop = affine(probe)}, 1e-2),
       "raw inputs depend on the units")
  -- The statistics survive a checkpoint.
  local dir = T.tmpdir() .. "/norm"
  b:save(dir)
  local b2 = iwm.agent.load(dir)
  T.eq(b2:info().obs_stats, st)
  T.eq(b2.model:encode{prop = probe}, b.model:encode{prop = probe})
end)

-- Feeds an episode of `len` transitions (random observations, actions, rewards).
local function episode(agent, rng, len, opts)
  local function obs() local r = {} for k = 1, 24 do r[k] = rng:normal() end return r end
  agent:observe{obs = {prop = {obs()}}, first = {true}, prior = opts.prior}
  for _ = 1, len do
    local a = {}
    for k = 1, 6 do a[k] = rng:uniform(-1, 1) end
    agent:observe{obs = {prop = {obs()}}, action = {a}, reward = {opts.reward or rng:normal()},
                  prior = opts.prior}
  end
end

T.case("prior data: its own buffer, counted apart, sampled beside online data, resumed", function()
  local rng = make_rng(9)
  local a = iwm.agent.new(tiny{prior_ratio = 0.5})
  T.fails(function() a:update(1) end, "holds no episode")
  episode(a, rng, 40, {prior = true})
  local info = a:info()
  T.eq(info.prior_size, 41)
  T.eq(info.env_steps, 0, "prior transitions are not env steps")
  T.eq(info.buffer_size, 0)
  -- Prior data alone can be trained on (pretraining before any online step).
  local s = a:update(3)
  T.ok(s.consistency_loss == s.consistency_loss and s.value_loss > 0)
  episode(a, rng, 40, {prior = false})
  T.eq(a:info().env_steps, 40)
  a:update(2)
  local dir = T.tmpdir() .. "/prior"
  a:save(dir)
  local b = iwm.agent.load(dir)
  T.eq(b:info().prior_size, 41)
  local sa, sb = a:update(2), b:update(2)
  T.eq(sa, sb, "a resumed agent continues bit for bit, prior buffer included")
  -- prior_ratio = 0 never samples the prior buffer: with no online data it cannot update.
  local c = iwm.agent.new(tiny{prior_ratio = 0})
  episode(c, rng, 40, {prior = true})
  T.fails(function() c:update(1) end, "holds no episode")
  T.fails(function() iwm.agent.new(tiny{prior_ratio = 1.5}) end, "prior_ratio must be in")
end)

T.case("bc_coef: the policy prior clones the prior data's actions", function()
  -- Prior data whose action is always a_star: with behaviour cloning the policy's mean action
  -- moves to it; without, nothing pulls it there.
  local a_star = {0.6, -0.4, 0.2, 0.0, -0.7, 0.3}
  local function train_on(bc)
    local rng = make_rng(11)
    local ag = iwm.agent.new(tiny{bc_coef = bc, mpc = false, eval_mpc = false, batch_size = 16})
    for _ = 1, 4 do
      ag:observe{obs = {prop = {(function() local r = {} for k = 1, 24 do r[k] = rng:normal() end return r end)()}},
                 first = {true}, prior = true}
      for _ = 1, 30 do
        local o = {}
        for k = 1, 24 do o[k] = rng:normal() end
        ag:observe{obs = {prop = {o}}, action = {a_star}, reward = {rng:normal()}, prior = true}
      end
    end
    local s = ag:update(300)
    local probe = {}
    for k = 1, 24 do probe[k] = rng:normal() end
    local act = ag:act({prop = probe}, {eval = true})
    local worst = 0
    for k = 1, 6 do worst = math.max(worst, math.abs(act[k] - a_star[k])) end
    return worst, s
  end
  local with, s = train_on(1.0)
  T.ok(with < 0.1, "cloned within 0.1 (worst " .. with .. ")")
  T.ok(s.bc_loss ~= nil and s.bc_loss < 0.02, "bc_loss reported and small")
  local without = train_on(0)
  T.ok(without > 0.3, "no cloning without bc_coef (worst " .. without .. ")")
end)

T.case("weights-only checkpoints: small, load and act like the original", function()
  local rng = make_rng(2)
  local a = iwm.agent.new(tiny{obs_norm = true, mpc = false})
  episode(a, rng, 60, {prior = false})
  a:update(4)
  local full, small = T.tmpdir() .. "/full", T.tmpdir() .. "/small"
  a:save(full)
  a:save(small, {training_state = false})
  T.ok(io.open(small .. "/train_state.safetensors") == nil, "no training state written")
  local function size(p) local f = io.open(p, "rb"); local n = f:seek("end"); f:close(); return n end
  T.ok(size(small .. "/model.safetensors") < size(full .. "/model.safetensors"), "no target copy")
  local b = iwm.agent.load(small)
  local probe = {}
  for i = 1, 3 do probe[i] = {} for k = 1, 24 do probe[i][k] = rng:normal() end end
  T.eq(b:act({prop = probe}, {eval = true}), a:act({prop = probe}, {eval = true}))
  T.eq(b:info().updates, a:info().updates)
  -- It can go on training (fresh optimiser moments, empty buffers).
  episode(b, rng, 20, {prior = false})
  b:update(1)
  T.fails(function() a:save(small, {trainig_state = false}) end, "unknown option")
end)

T.run()
