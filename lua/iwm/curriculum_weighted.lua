-- A curriculum plug-in: success-rate-weighted sampling over levels. The displacement range
-- [0, B] (B = disassembly distance + margin) is cut into `levels` equal bins; every
-- `min_episodes` recorded episodes the curriculum draws the bin for the next episodes with
-- probability proportional to floor + (1 - s_k), where s_k is bin k's success rate so far
-- (its Beta(1, 1) posterior mean), so bins the agent fails more are sampled more and solved
-- bins are still revisited. The draw uses a seeded generator kept in the state, so a resumed
-- run draws what the uninterrupted run would. Episodes are credited to the bin in force when
-- they are recorded. Requiring the module registers the kind "weighted" with
-- iwm.curriculum, so train.resume restores it.
--   local weighted = require("iwm.curriculum_weighted")
--   weighted.new{disassembly_m=, margin_m=, levels=, min_episodes=, floor=, seed=}
--                               a curriculum (cur:reset_range(), cur:record(success),
--                               cur:level(), cur:state(), as iwm.curriculum's)
--   weighted.weights(cur)       the current sampling probabilities of the bins (sum 1)
--   weighted.from_state(t)      the curriculum of cur:state() (registered as "weighted")
local curriculum = require("iwm.curriculum")

local weighted = {}
local Weighted = {}
Weighted.__index = Weighted

-- 64-bit LCG (Knuth's MMIX constants; Lua integers wrap): a uniform number in [0, 1).
local function next_uniform(self)
  self.rng = self.rng * 6364136223846793005 + 1442695040888963407
  return ((self.rng >> 11) & ((1 << 53) - 1)) / (1 << 53)
end

function weighted.new(o)
  iwm.check_options(o, {disassembly_m = "number", margin_m = "number?", levels = "integer?",
                        min_episodes = "integer?", floor = "number?", seed = "integer?"},
                    "weighted.new")
  if o.disassembly_m <= 0 then
    error(string.format("weighted.new: disassembly_m must be > 0 (got %g)", o.disassembly_m), 2)
  end
  local levels = o.levels or 5
  if levels < 1 or levels > 1000 then
    error(string.format("weighted.new: levels must be in 1..1000 (got %d)", levels), 2)
  end
  local floor = o.floor or 0.1
  if floor <= 0 then error(string.format("weighted.new: floor must be > 0 (got %g)", floor), 2) end
  local min_episodes = o.min_episodes or 10
  if min_episodes < 1 then
    error(string.format("weighted.new: min_episodes must be >= 1 (got %d)", min_episodes), 2)
  end
  local self = setmetatable({
    kind = "weighted", upper = o.disassembly_m + (o.margin_m or 0.01), levels = levels,
    min_episodes = min_episodes, floor = floor, rng = o.seed or iwm.seed(), current = 1,
    since_draw = 0, successes = {}, episodes = {}, draws = 0,
  }, Weighted)
  for k = 1, levels do self.successes[k], self.episodes[k] = 0, 0 end
  return self
end

function weighted.weights(self)
  local w, total = {}, 0
  for k = 1, self.levels do
    local s = (self.successes[k] + 1) / (self.episodes[k] + 2)
    w[k] = self.floor + (1 - s)
    total = total + w[k]
  end
  for k = 1, self.levels do w[k] = w[k] / total end
  return w
end

function Weighted:reset_range()
  local width = self.upper / self.levels
  return {disp_min = (self.current - 1) * width, disp_max = self.current * width}
end

function Weighted:level() return (self.current - 0.5) / self.levels end

-- Adds one episode to the current bin; every min_episodes, draws the next bin. Returns true
-- when the bin changed (the caller then applies reset_range()).
function Weighted:record(success)
  if type(success) ~= "boolean" then
    error("Weighted:record: success must be a boolean (got " .. type(success) .. ")", 2)
  end
  local k = self.current
  self.episodes[k] = self.episodes[k] + 1
  if success then self.successes[k] = self.successes[k] + 1 end
  self.since_draw = self.since_draw + 1
  if self.since_draw < self.min_episodes then return false end
  self.since_draw = 0
  self.draws = self.draws + 1
  local u, acc = next_uniform(self), 0
  local w = weighted.weights(self)
  local pick = self.levels
  for i = 1, self.levels do
    acc = acc + w[i]
    if u < acc then pick = i; break end
  end
  self.current = pick
  return pick ~= k
end

function Weighted:state()
  local t = {}
  for key, v in pairs(self) do
    if type(v) == "table" then
      local copy = {}
      for i, x in ipairs(v) do copy[i] = x end
      t[key] = copy
    else
      t[key] = v
    end
  end
  return t
end

function weighted.from_state(t)
  local function bad(what)
    error("weighted.from_state: not a weighted curriculum state (" .. what .. ")", 3)
  end
  if t.kind ~= "weighted" then bad("kind is " .. tostring(t.kind)) end
  for _, key in ipairs({"upper", "floor"}) do
    if type(t[key]) ~= "number" then bad(key .. " is " .. type(t[key])) end
  end
  for _, key in ipairs({"levels", "min_episodes", "rng", "current", "since_draw", "draws"}) do
    if math.type(t[key]) ~= "integer" then bad(key .. " is not an integer") end
  end
  if type(t.successes) ~= "table" or #t.successes ~= t.levels or type(t.episodes) ~= "table"
      or #t.episodes ~= t.levels then
    bad("successes and episodes must hold one count per level")
  end
  local self = setmetatable({}, Weighted)
  for key, v in pairs(t) do self[key] = v end
  self.successes, self.episodes = {}, {}
  for k = 1, t.levels do self.successes[k], self.episodes[k] = t.successes[k], t.episodes[k] end
  return self
end

curriculum.register("weighted", weighted.from_state)

return weighted
