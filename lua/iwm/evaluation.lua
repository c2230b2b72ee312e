-- Sharded evaluation: a checkpoint's episodes from the hardest reset, split over the ranks
-- of iwm.dist, with results that do not depend on how many ranks ran them.
--   local evaluation = require("iwm.evaluation")
--   evaluation.run{agent=, assemblies=, episodes=, envs_per_assembly=, seed=, camera=, ...}
--                       (also image_size=, noise=, scene=, reward=: as for train.pool)
--                       -> on rank 0: {per_assembly = {id = {episodes=, successes=, rate=}},
--                       success_rate=, episodes=, rows = {{id, episode, success (0/1),
--                       return, final height m, end reason, step-limit steps}, ...} of every
--                       rank in (assembly,
--                       episode) order}; on other ranks: their own share (rows left out)
--   evaluation.write_episodes(path, rows)   episodes.csv: assembly, episode, success,
--                       return, final_height_m, end_reason, step_limit_steps (numbers as
--                       %.17g: exact; step_limit_steps: control steps in which the integrator
--                       reached CPodes' internal step limit)
-- The work is cut into blocks of envs_per_assembly episodes of one assembly (the last block
-- of an assembly may be shorter); block j goes to rank j % size. A block runs as one pool
-- of envs_per_assembly envs stepped together under one planner call, each env seeded by
-- Rng(seed, stream(assembly, episode)) and the planner's stream by the block's indices,
-- never by the rank, so every episode is the same computation (bit for bit) for any number
-- of ranks (at a fixed thread count, as for every result of the engine). Episodes end at
-- the time limit or a divergence; the return is the sum of the reward function's values
-- (default: iwm.reward's composite). Envs that end early keep stepping until the block is
-- done; their later episodes are not counted.
local reward_lib = require("iwm.reward")
local train = require("iwm.train")

local evaluation = {}

-- One rank without MPI (built without libopenmpi-dev): the same calls, as identities.
local single = {rank = function() return 0 end, size = function() return 1 end,
                gather = function(v) return {v} end, barrier = function() end}
local function dist() return iwm.dist or single end

-- A stable number for an assembly id: its value for numeric ids ("00015" -> 15), else a
-- 32-bit FNV-1a hash of the string; episode streams are id * 2^20 + episode.
local function id_number(id)
  local n = tonumber(id)
  if n and n == math.floor(n) and n >= 0 and n < 2 ^ 31 then return math.floor(n) end
  local h = 2166136261
  for i = 1, #id do h = ((h ~ id:byte(i)) * 16777619) & 0xffffffff end
  return h
end
local EPISODES_MAX = 1 << 20
local function stream(id, k) return id_number(id) * EPISODES_MAX + k end
evaluation.stream = stream

-- The blocks of the whole evaluation, in (assembly, episode) order.
local function blocks(ids, episodes, per)
  local out = {}
  for a, id in ipairs(ids) do
    for first = 1, episodes, per do
      out[#out + 1] = {assembly = a, id = id, first = first, last = math.min(first + per - 1, episodes),
                       index = (first - 1) // per}
    end
  end
  return out
end

-- Runs one block on pool (its envs all of the block's assembly) -> rows.
local function run_block(o, pool, layout, b, reward)
  local n = pool:size()
  for i = 1, n do
    local env = pool:env(i)
    env:set_seed(o.seed, stream(b.id, b.first + i - 1))
    local spec = env:reset_spec()
    env:set_reset{disp_min = spec.hardest, disp_max = spec.hardest}
  end
  -- A different seed for the planner than for the scenes of the same indices.
  o.agent:set_act_seed(o.seed + 0x5eed, stream(b.id, b.index))
  local prop = pool:reset()
  local first, prev, ret, success, result = {}, {}, {}, {}, {}
  for i = 1, n do first[i], prev[i], ret[i], success[i] = true, 0, 0, false end
  local open = n
  while open > 0 do
    local actions = o.agent:act(train.observe(pool, layout, prop), {eval = true, first = first})
    local next_prop, terms = pool:step(actions)
    for i = 1, n do
      first[i] = false
      if not result[i] then
        local r = reward(terms, i, prev[i])
        prev[i], ret[i] = r, ret[i] + r
        success[i] = success[i] or terms.success_any[i] == true or terms.success_any[i] == 1
        if terms.done[i] == true or terms.done[i] == 1 then
          local limit = terms.step_limit_steps
          result[i] = {b.id, b.first + i - 1, success[i] and 1 or 0, ret[i], terms.height[i],
                       terms.reason and terms.reason[i] or "", limit and limit[i] or 0}
          open = open - 1
        end
      end
    end
    prop = next_prop
  end
  local rows = {}
  for i = 1, b.last - b.first + 1 do rows[i] = result[i] end
  return rows
end

local function summarise(rows, ids)
  local per, total_s = {}, 0
  for _, id in ipairs(ids) do per[id] = {episodes = 0, successes = 0, rate = 0} end
  for _, r in ipairs(rows) do
    local p = per[r[1]]
    p.episodes, p.successes = p.episodes + 1, p.successes + r[3]
    total_s = total_s + r[3]
  end
  for _, p in pairs(per) do p.rate = p.successes / math.max(p.episodes, 1) end
  return {per_assembly = per, success_rate = total_s / math.max(#rows, 1), episodes = #rows}
end

function evaluation.run(o)
  iwm.check_options(o, {agent = "userdata", assemblies = "table", episodes = "integer",
                        envs_per_assembly = "integer?", seed = "integer?", camera = "any?",
                        image_size = "integer?", noise = "boolean?", scene = "any?",
                        reward = "function?"}, "evaluation.run")
  local per = o.envs_per_assembly or 10
  if o.episodes < 1 or o.episodes >= EPISODES_MAX then
    error(string.format("evaluation.run: episodes must be in 1..%d (got %d)", EPISODES_MAX - 1, o.episodes), 2)
  end
  if per < 1 then error("evaluation.run: envs_per_assembly must be >= 1 (got " .. per .. ")", 2) end
  local seed = o.seed or 1
  local reward = o.reward or reward_lib.composite{}
  local d = dist()
  local rank, size = d.rank(), d.size()
  local ids, by_id = {}, {}
  for k, a in ipairs(o.assemblies) do
    local info = type(a) == "userdata" and a.info and a:info() or {}
    local id = info.id or string.format("%05d", k)
    ids[k], by_id[id] = id, a
  end
  local all = blocks(ids, o.episodes, per)
  local mine, pools, todo = {}, {}, {}
  for j, b in ipairs(all) do
    if (j - 1) % size == rank then todo[#todo + 1] = b end
  end
  local p = iwm.progress{total = #todo, label = size > 1 and ("evaluate rank " .. rank) or "evaluate"}
  local done = 0
  for _, b in ipairs(todo) do
    local pl = pools[b.id]
    if not pl then
      -- One pool per assembly on this rank, reused by its blocks (every env reseeded).
      local pool, layout = train.pool{assemblies = {by_id[b.id]}, envs_per_assembly = per,
                                      seed = seed, camera = o.camera, image_size = o.image_size,
                                      noise = o.noise, scene = o.scene}
      pl = {pool = pool, layout = layout}
      pools = {[b.id] = pl}  -- the previous assembly's pool is no longer needed
    end
    for _, r in ipairs(run_block({agent = o.agent, seed = seed}, pl.pool, pl.layout, b, reward)) do
      mine[#mine + 1] = r
    end
    done = done + 1
    p:update(done)
  end
  p:finish()
  local gathered = d.gather(mine, 0)
  if rank ~= 0 then return summarise(mine, ids) end  -- this rank's share, no rows
  local rows = {}
  for _, part in ipairs(gathered) do
    for _, r in ipairs(part) do rows[#rows + 1] = r end
  end
  local order = {}
  for k, id in ipairs(ids) do order[id] = k end
  table.sort(rows, function(x, y)
    if x[1] ~= y[1] then return order[x[1]] < order[y[1]] end
    return x[2] < y[2]
  end)
  local out = summarise(rows, ids)
  out.rows = rows
  return out
end

function evaluation.write_episodes(path, rows)
  local lines = {"assembly,episode,success,return,final_height_m,end_reason,step_limit_steps"}
  for _, r in ipairs(rows) do
    lines[#lines + 1] = string.format("%s,%d,%d,%.17g,%.17g,%s,%d", r[1], r[2], r[3], r[4], r[5],
                                      (tostring(r[6]):gsub("[,\n\"]", " ")), r[7] or 0)
  end
  iwm.write_file(path, table.concat(lines, "\n") .. "\n")
  return path
end

return evaluation
