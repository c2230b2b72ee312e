-- timeout: 120
-- iwm.nn from Lua: tensors, tape ops and gradients, layers, a regression that trains, checkpoints,
-- and named errors for bad shapes, NaN inputs and misuse (the process survives each one).
local T = require("iwm.test")
local nn = iwm.nn

T.case("tensors round-trip through tables", function()
  local t = nn.tensor{{1, 2, 3}, {4, 5, 6}}
  local r, c = t:shape()
  T.eq(r, 2); T.eq(c, 3); T.eq(#t, 2)
  T.eq(t:get(2, 3), 6)
  t:set(1, 1, -1)
  T.eq(t:to_table(), {{-1, 2, 3}, {4, 5, 6}})
  T.eq(nn.tensor{rows = 1, cols = 2, data = {7, 8}}:flat(), {7, 8})
  local img = nn.tensor{rows = 1, cols = 4, image = {1, 2, 2}}
  T.eq(select(5, img:shape()), 2)
  T.ok(tostring(t):find("Tensor%[2, 3%]"))
end)

T.case("gradients of a small graph", function()
  local tape = nn.tape()
  local x = tape:input(nn.tensor{{1, 2}, {3, 4}}, true)
  local y = (x * x):sum()           -- d/dx = 2x
  tape:backward(y)
  T.eq(y:value():get(1, 1), 30)
  T.eq(x:grad():to_table(), {{2, 4}, {6, 8}})
  local s = tape:input(nn.tensor{{0, 0, 0, 0, 0, 0, 0, 0}}):simnorm(8)
  T.near(s:value():get(1, 3), 0.125, 1e-7)
  -- The batch axis: stack rows, slice them, and the gradient finds its way back.
  tape:reset()
  local p = tape:input(nn.tensor{{1, 2}}, true)
  local q = tape:input(nn.tensor{{3, 4}, {5, 6}}, true)
  local st = nn.stack_rows{p, q}
  T.eq(st:value():to_table(), {{1, 2}, {3, 4}, {5, 6}})
  local mid = st:slice_rows(2, 2)                 -- rows 2..3: q
  T.eq(mid:value():to_table(), {{3, 4}, {5, 6}})
  tape:backward((mid * mid):sum() + st:slice_rows(1, 1):sum())
  T.eq(p:grad():to_table(), {{1, 1}})
  T.eq(q:grad():to_table(), {{6, 8}, {10, 12}})
  T.fails(function() st:slice_rows(3, 2) end, "nn.slice_rows: rows %[2, 4%) out of range")
  T.fails(function() nn.stack_rows{p, tape:input(nn.zeros(1, 3))} end,
          "nn.stack_rows: input 2 has 3 columns %(expected 2%)")
end)

T.case("an mlp learns a regression", function()
  local n = 64
  local xs, ys = {}, {}
  for i = 1, n do
    local a = (i - 1) / (n - 1) * 2 - 1
    xs[i] = {a}
    ys[i] = {math.sin(3 * a)}
  end
  local x, y = nn.tensor(xs), nn.tensor(ys)
  local net = nn.mlp{input = 1, hidden = {32, 32}, output = 1, seed = 3}
  local opt = nn.adam{params = net, lr = 3e-3, clip = 20}
  local tape = nn.tape()
  local first, last
  for step = 1, 300 do
    tape:reset()
    local loss = nn.mse(net:forward(tape:input(x)), tape:input(y))
    tape:backward(loss)
    opt:step()
    last = loss:value():get(1, 1)
    first = first or last
  end
  T.ok(first > 0.2, "initial loss " .. first)
  T.ok(last < 0.01, "final loss " .. last)
  T.eq(opt:steps(), 300)
  -- inference through __call matches the tape's forward
  local pred = net(x)
  T.near(pred:get(10, 1), ys[10][1], 0.15)
end)

T.case("layers, parameters and checkpoints", function()
  local q = nn.ensemble{members = 3, input = 6, hidden = {16}, output = 5, seed = 1}
  local p = q:parameters()
  local r, c = p["0.weight"]:shape()
  T.eq(r, 48); T.eq(c, 6)
  T.eq(q:num_parameters(), 3 * (6 * 16 + 16 + 32 + 16 * 5 + 5))
  local dir = T.tmpdir()
  q:save(dir .. "/q.safetensors")
  local q2 = nn.ensemble{members = 3, input = 6, hidden = {16}, output = 5, seed = 2}
  q2:load(dir .. "/q.safetensors")
  T.eq(q2:parameters()["1.bias"]:flat(), p["1.bias"]:flat())
  local wrong = nn.ensemble{members = 3, input = 7, hidden = {16}, output = 5}
  T.fails(function() wrong:load(dir .. "/q.safetensors") end,
          "'0.weight' has shape %[3,16,6%] %(expected %[3,16,7%]%)")
  local conv = nn.conv2d{in_channels = 1, out_channels = 2, kernel = 3, stride = 2, act = "relu"}
  local out = conv(nn.tensor{rows = 1, cols = 25, image = {1, 5, 5}})
  T.eq(select(2, out:shape()), 8)
  -- One layer serves any image size; a bad one is a named error.
  T.eq({conv(nn.tensor{rows = 2, cols = 49, image = {1, 7, 7}}):shape()}, {2, 18, 2, 3, 3})
  T.fails(function() conv(nn.tensor{rows = 1, cols = 4, image = {1, 2, 2}}) end,
          "nn.conv2d: image 2x2 is smaller than the kernel 3")
  T.fails(function() conv(nn.tensor{rows = 1, cols = 50, image = {2, 5, 5}}) end,
          "expected an image batch with 1 channels")
end)

T.case("bad input gives named errors", function()
  local tape = nn.tape()
  local a = tape:input(nn.zeros(2, 3))
  local b = tape:input(nn.zeros(3, 3))
  T.fails(function() return a + b end, "nn.add: shapes %[2, 3%] and %[3, 3%] differ")
  T.fails(function() nn.tensor{{1, 0 / 0}} end, "must be finite")
  T.fails(function() nn.zeros(1, 1):set(1, 1, 0 / 0) end, "must be finite")
  local nan = tape:input(nn.tensor{{-1}}):log()          -- NaN made inside a graph
  T.fails(function() tape:input(nan:value()) end, "Tape:input: non%-finite value %-?nan at row 1, col 1")
  T.fails(function() tape:backward(nan:sum()) end, "loss is not finite")
  local net = nn.mlp{input = 4, output = 2}
  T.fails(function() net:forward(a) end, "input has 3 features %(expected 4%)")
  T.fails(function() net(nn.zeros(1, 5)) end, "input has 5 features")
  T.fails(function() nn.mlp{input = 4, output = 2, hiden = {3}} end, "hiden")
  T.fails(function() nn.mlp{input = 4, output = 2, act = "gelu"} end, "unknown activation 'gelu'")
  T.fails(function() nn.mlp{input = 4, output = 5, act = "simnorm"} end,
          "SimNorm output needs a multiple of 8 features %(got 5%)")
  T.fails(function() nn.tensor{{1, 2}, {3}} end, "row 2 has 1 values %(expected 2")
  T.fails(function() tape:backward(a) end, "loss must be 1 x 1")
  tape:reset()
  T.fails(function() return a:relu() end, "stale Var")
  T.fails(function() nn.adam{params = net} end, "lr")
  T.fails(function() nn.tensor{rows = 2, cols = 2, data = {1}} end, "data has 1 values")
end)

-- Issue 17: iwm.nn's layers are the world model's. An nn.mlp loaded with a trained agent's
-- dynamics head (m:load with a prefix) computes what the agent's rollout computes, to the bit:
-- both run the same kernels (nn/kernels.h) in the same order.
T.case("nn.mlp with an agent's dynamics head equals the agent's rollout", function()
  local cfg = {preset = "1M", action_dim = 2, prop_dim = 4, use_depth = false, mlp_dim = 32,
               latent_dim = 16, enc_dim = 32, batch_size = 8, seed_steps = 10, threads = 1,
               buffer_capacity = 200, seed = 3}
  local a = iwm.agent.new(cfg)
  local env = iwm.agent.point_mass{num_envs = 2, image_size = 40, episode_steps = 8, seed = 4}
  a:observe{obs = env:observation(), first = true}
  for _ = 1, 12 do
    local acts = a:act(env:observation())
    local r = env:step(acts)
    a:observe{obs = r.next_obs, action = acts, reward = r.reward}
  end
  a:update(3)  -- weights away from their initial values
  local dir = T.tmpdir() .. "/nn_head_ckpt"
  a:save(dir)
  local dyn = nn.mlp{input = 16 + 2, hidden = {32, 32}, output = 16, act = "simnorm"}
  dyn:load(dir .. "/model.safetensors", {prefix = "dynamics."})
  local z = a.model:encode(env:observation())
  local acts = {{0.5, -0.25}, {-1, 0.75}}
  local next_z = a.model:rollout(z, {acts}).latents[2]
  local rows = {}
  for i = 1, 2 do
    local row = {}
    for j = 1, 16 do row[j] = z[i][j] end
    row[17], row[18] = acts[i][1], acts[i][2]
    rows[i] = row
  end
  local y = dyn(nn.tensor(rows)):to_table()
  local worst = 0
  for i = 1, 2 do
    for j = 1, 16 do worst = math.max(worst, math.abs(y[i][j] - next_z[i][j])) end
  end
  T.eq(worst, 0.0)
  T.fails(function() dyn:load(dir .. "/model.safetensors", {prefix = "reward."}) end,
          "'reward%.2%.weight' has shape %[101,32%]")
  T.fails(function() dyn:load(dir .. "/model.safetensors", {prefx = "x"}) end, "prefx")
  -- The policy prior likewise: its head in an nn.mlp, then nn.squashed_gaussian (the kernel
  -- the agent acts with), gives agent.model:policy's actions to the bit.
  local pi = nn.mlp{input = 16, hidden = {32, 32}, output = 4}
  pi:load(dir .. "/model.safetensors", {prefix = "pi."})
  local eps = {{0.3, -1.2}, {0.8, 0.1}}
  local want = a.model:policy(z, eps)
  local pt = nn.tape()
  local got = nn.squashed_gaussian(pi:forward(pt:input(nn.tensor(z))), pt:input(nn.tensor(eps)),
                                   -10, 2):value():to_table()
  local worst_pi = 0
  for i = 1, 2 do
    for j = 1, 2 do worst_pi = math.max(worst_pi, math.abs(got[i][j] - want[i][j])) end
  end
  T.eq(worst_pi, 0.0)
  T.fails(function() a.model:policy(z, {{0, 0}}) end, "eps has 1 rows %(expected 2")
  -- The agent's reward loss on the tape: two-hot cross-entropy of scalar targets.
  local tape = nn.tape()
  local logits = tape:input(nn.tensor{{0, 1, 2, 3, 4}, {4, 3, 2, 1, 0}}, true)
  local l = nn.two_hot_cross_entropy(logits, tape:input(nn.tensor{{0.5}, {-0.5}}),
                                     {bins = 5, vmin = -2, vmax = 2})
  tape:backward(l:sum())
  local grad = logits:grad():to_table()
  local s = 0
  for j = 1, 5 do s = s + grad[1][j] end
  T.near(s, 0.0, 1e-6)  -- softmax minus a distribution: each row's gradient sums to zero
  T.fails(function() nn.two_hot_cross_entropy(logits, tape:input(nn.zeros(2, 1))) end,
          "logits have 5 columns %(expected 101 bins%)")
  -- Its read-out: symexp of the expected bin; equal logits give the middle bin, symexp(0) = 0.
  local flat = tape:input(nn.zeros(1, 5), true)
  local q = nn.two_hot_decode(flat, {bins = 5, vmin = -2, vmax = 2})
  T.near(q:value():to_table()[1][1], 0.0, 1e-7)
  local peaked = nn.two_hot_decode(tape:input(nn.tensor{{0, 0, 0, 0, 30}}), {bins = 5, vmin = -2,
                                   vmax = 2})
  T.near(peaked:value():to_table()[1][1], math.exp(2) - 1, 1e-4)  -- all mass on the top bin, symlog 2
  tape:backward(q:sum())
  T.near(flat:grad():to_table()[1][5], 0.2 * 2, 1e-6)  -- p_j (bin_j - y) exp(|y|) at y = 0: 0.2 x 2
  T.fails(function() nn.two_hot_decode(flat, {bins = 5, vmn = 0}) end, "vmn")
  -- The policy's squashed Gaussian: mu = 0.5, x = 0 on [-2, 2] gives log sigma = 0 (sigma 1).
  local out = tape:input(nn.tensor{{0.5, 0}}, true)
  local pa = nn.squashed_gaussian(out, tape:input(nn.tensor{{0.25}}), -2, 2):value():to_table()
  T.near(pa[1][1], math.tanh(0.75), 1e-6)
  T.near(pa[1][2], 0.0, 1e-7)
  T.fails(function() nn.squashed_gaussian(out, tape:input(nn.zeros(1, 2)), -2, 2) end,
          "expected %[B, 2A%] and %[B, A%]")
end)

T.run()
