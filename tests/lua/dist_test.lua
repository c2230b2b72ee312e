-- timeout: 60
-- iwm.dist: ranks and collectives, checked against sums each rank computes itself (every
-- rank's data are a function of its rank). ctest runs it as one rank (every collective is
-- the identity) and as a 2-rank job (tests/dist/CMakeLists.txt: lua.dist_test_mpi2).
local T = require("iwm.test")

if not iwm.dist then
  T.case("dist", function() T.skip("built without MPI (libopenmpi-dev)") end)
  return T.run()
end
local d = iwm.dist
local rank, size = d.rank(), d.size()

local function serial_sum(n, f)
  local s = {}
  for i = 1, n do
    s[i] = 0
    for r = 0, size - 1 do s[i] = s[i] + f(r, i) end
  end
  return s
end

T.case("rank and size", function()
  T.ok(rank >= 0 and rank < size, rank .. " of " .. size)
  if not os.getenv("OMPI_COMM_WORLD_SIZE") and not os.getenv("PMIX_RANK") then
    T.eq(size, 1, "a plain iwm is one rank")
    T.eq(d.describe(), "single rank (no MPI)")
  else
    T.ok(d.describe():find("rank " .. rank .. " of " .. size, 1, true), d.describe())
  end
  d.barrier()
end)

T.case("allreduce of tables (float64) and Arrays (float32), sum and mean", function()
  local f = function(r, i) return (r + 1) * 0.25 + i end
  local t = {}
  for i = 1, 1000 do t[i] = f(rank, i) end
  T.ok(d.allreduce(t) == t, "in place")
  T.eq(t, serial_sum(1000, f))
  local a = iwm.array(serial_sum(6, function() return 0 end), {2, 3})
  for i = 1, 6 do a[i] = f(rank, i) end
  d.allreduce(a, "mean")
  local want = serial_sum(6, f)
  for i = 1, 6 do T.eq(a[i], want[i] / size) end
  T.eq(a:shape(), {2, 3})
  -- float16 on the wire: within half's 11 significant bits of the float32 mean.
  local h = iwm.array(serial_sum(1000, function() return 0 end), {1000})
  local g = function(r, i) return math.sin(i * (r + 1)) * 1e-3 end
  for i = 1, 1000 do h[i] = g(rank, i) end
  T.ok(d.allreduce(h, "mean", "float16") == h, "in place")
  local exact = serial_sum(1000, g)
  for i = 1, 1000 do T.near(h[i], exact[i] / size, 2e-3 * 1e-3 * size) end
  T.fails(function() d.allreduce({1, 2}, "sum", "float16") end, "precision float16 takes an iwm.Array")
  T.fails(function() d.allreduce(h, "sum", "half") end, "unknown precision 'half'")
end)

T.case("broadcast and gather of Arrays and plain values", function()
  local root = size - 1
  local v = d.broadcast(rank == root and {name = "cfg", n = 3, list = {1, 2.5, "x"}, ok = true} or nil,
                        root)
  T.eq(v, {name = "cfg", n = 3, list = {1, 2.5, "x"}, ok = true})
  T.eq(d.broadcast(rank == 0 and 0.1 or 7, 0), 0.1, "numbers round-trip exactly")
  local a = d.broadcast(iwm.array({rank, rank + 1, rank + 2}, {1, 3}), 0)
  T.eq(a:totable(), {0, 1, 2})
  T.eq(a:shape(), {1, 3})
  local g = d.gather({rank = rank, sq = rank * rank}, 0)
  local ga = d.gather(iwm.array({rank}), root)
  if rank == 0 then
    T.eq(#g, size)
    for r = 0, size - 1 do T.eq(g[r + 1], {rank = r, sq = r * r}) end
  else
    T.eq(g, nil, "only root receives")
  end
  if rank == root then
    for r = 0, size - 1 do T.eq(ga[r + 1]:totable(), {r}) end
  end
end)

T.case("bad input is a named error on every rank", function()
  T.fails(function() d.allreduce({1, 2}, "max") end, "iwm.dist.allreduce: unknown reduction 'max'")
  T.fails(function() d.allreduce("x") end, "iwm.dist.allreduce: values must be an iwm.Array")
  T.fails(function() d.allreduce({1, 0 / 0}) end, "iwm.dist.allreduce")
  T.fails(function() d.broadcast(1, size) end, "iwm.dist.broadcast: root must be a rank %(got " .. size)
  T.fails(function() d.gather(1, -1) end, "iwm.dist.gather: root must be a rank")
  T.fails(function() d.gather(1) end, "iwm.dist.gather: wrong number of arguments")
  if size > 1 then
    local t = {}
    for i = 1, rank + 1 do t[i] = i end
    T.fails(function() d.allreduce(t) end, "the table length differs between ranks")
  end
  -- A value that cannot be sent fails on every rank (the others are told, not left waiting).
  T.fails(function() d.broadcast(rank == 0 and print or nil, 0) end, "iwm.json.encode")
  T.fails(function() d.gather(rank == size - 1 and print or 1, 0) end, "iwm%.dist%.gather: ")
  d.barrier()
end)

T.case("data-parallel updates keep the weights identical on every rank", function()
  if not iwm.agent then T.skip("built without the agent") end
  local function agent()
    return iwm.agent.new{preset = "1M", action_dim = 2, prop_dim = 4, use_depth = false,
                         mlp_dim = 32, latent_dim = 16, enc_dim = 32, batch_size = 8,
                         seed_steps = 4, buffer_capacity = 200, threads = 1, seed = 5}
  end
  -- Each rank's own experience (seeded by its rank): without the allreduce the copies part.
  local function feed(a)
    math.randomseed(100 + rank)
    local function obs() return {prop = {{math.random(), math.random(), math.random(), math.random()}}} end
    a:observe{obs = obs(), first = {true}}
    for _ = 1, 30 do
      a:observe{obs = obs(), action = {{2 * math.random() - 1, 2 * math.random() - 1}},
                reward = {math.random()}}
    end
  end
  local a = agent()
  T.fails(function() d.data_parallel(a, {check_evry = 1}) end, "unknown option 'check_evry'")
  d.data_parallel(a, {check_every = 1})
  feed(a)
  local h0 = d.weights_hash(a)
  a:update(3)
  local h = d.weights_hash(a)
  T.ok(h ~= h0, "the updates changed the weights")
  local all = d.gather(h, 0)
  if rank == 0 then
    for r = 1, size do T.eq(all[r], h, "rank " .. (r - 1) .. "'s weights") end
  end
  -- The same run without data parallelism: each rank learns from its own data only.
  local b = agent()
  feed(b)
  b:update(3)
  local hb = d.gather(d.weights_hash(b), 0)
  if rank == 0 and size > 1 then T.ok(hb[1] ~= hb[2], "independent copies drift apart") end
  if size == 1 then T.eq(hb[1], h, "one rank: the reduction is the identity") end
  -- Gradients sent as float16: the copies stay identical too, and (with two ranks) end
  -- near, not at, the float32 weights.
  local c = agent()
  T.fails(function() d.data_parallel(c, {precision = "bfloat16"}) end,
          "iwm.dist.data_parallel: unknown precision 'bfloat16' %(expected float32 or float16%)")
  d.data_parallel(c, {check_every = 1, precision = "float16"})
  feed(c)
  c:update(3)
  local hc = d.weights_hash(c)
  local allc = d.gather(hc, 0)
  if rank == 0 then
    for r = 1, size do T.eq(allc[r], hc, "float16: rank " .. (r - 1) .. "'s weights") end
    if size > 1 then T.ok(hc ~= h, "float16 gradients are not the float32 ones") end
    if size == 1 then T.eq(hc, h, "one rank: float16 leaves the gradients as they are") end
  end
end)

T.case("data-parallel copies merge their observation statistics and Q scale", function()
  if not iwm.agent then T.skip("built without the agent") end
  local a = iwm.agent.new{preset = "1M", action_dim = 2, prop_dim = 4, use_depth = false,
                          mlp_dim = 32, latent_dim = 16, enc_dim = 32, batch_size = 8,
                          seed_steps = 4, buffer_capacity = 200, threads = 1, seed = 5,
                          obs_norm = true}
  d.data_parallel(a)
  -- Rank r observes 31 entries around r (different data on every rank).
  math.randomseed(300 + rank)
  local function obs() return {prop = {{rank + math.random(), math.random(), 2 * math.random(), 0.5}}} end
  a:observe{obs = obs(), first = {true}}
  for _ = 1, 30 do
    a:observe{obs = obs(), action = {{2 * math.random() - 1, 2 * math.random() - 1}},
              reward = {10 * (rank + 1) * math.random()}}
  end
  T.eq(a:info().obs_stats.count, 31, "entries count locally before an update")
  a:update(2)
  local st = a:info().obs_stats
  T.eq(st.count, 31 * size, "the update merged every rank's entries")
  -- The mean of dimension 1 over all ranks' entries: each rank's own mean, averaged.
  local all = d.gather({stats = st, scale = a:info().running_scale}, 0)
  if rank == 0 then
    for r = 2, size do
      T.eq(iwm.json.encode(all[r].stats), iwm.json.encode(all[1].stats), "rank " .. (r - 1) .. "'s statistics")
      T.eq(all[r].scale, all[1].scale, "rank " .. (r - 1) .. "'s Q scale")
    end
    if size > 1 then T.ok(st.mean[1] > 0.9 and st.mean[1] < 1.1, "dimension 1's mean spans the ranks") end
  end
end)

T.run()
