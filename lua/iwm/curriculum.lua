-- Per-assembly curricula over the initial plug displacement (AutoMate's sampling-based
-- curriculum, insertion-env.md section 8, kept per assembly as the paper describes).
-- A curriculum holds c in [0, B] with B = disassembly distance + margin: resets draw the
-- displacement d ~ U[c, B] above the inserted pose (c = 0 is the easiest, c = B the full,
-- hardest distribution). After a batch of finished episodes of its assembly it moves c by
-- the success rate S: S > up_threshold -> c += B * up_step; S < down_threshold ->
-- c -= B * down_step; clamped to [0, B]. AutoMate's rule stops there, so an agent that
-- keeps S between the thresholds never sees harder resets (in our runs: level 0.2 for
-- 10,000 env steps at S = 0.6-0.8); here `patience` batches in a row between them move c
-- up by half a step (patience = 0: AutoMate's rule exactly).
--   local curriculum = require("iwm.curriculum")
--   curriculum.new{kind=, disassembly_m=, margin_m=, up_threshold=, down_threshold=,
--                  up_step=, down_step=, min_episodes=, patience=}
--                               kind: "adaptive" (start easy, the default), "inverse" (start
--                               at the hardest setting, same rule), "none" (always hardest),
--                               "fixed" (c stays where `start` puts it)
--   cur:reset_range()           -> {disp_min=, disp_max=} for env:set_reset
--   cur:record(success)         adds one finished episode (boolean); moves c when
--                               min_episodes have been recorded since the last move
--   cur:level()                 c / B in [0, 1]
--   cur:state()                 a plain table for checkpoints (with its kind); from_state
--                               turns it back into a curriculum
--   curriculum.set(ids, opts)   one curriculum per assembly id: returns a table id -> cur
-- Curricula are plug-ins: any table with reset_range, record, level and state methods whose
-- state() carries `kind` resumes from a checkpoint once its kind is registered (train.resume
-- calls curriculum.from_state). lua/iwm/curriculum_weighted.lua is an example.
--   curriculum.register(kind, from_state)  from_state(t) -> a curriculum from its state();
--                               a kind is registered once (the built-in four are)
--   curriculum.from_state(t)    the curriculum of a state table, by the registered from_state
--                               of t.kind; an unregistered kind is an error naming it
--   curriculum.kinds()          the registered kinds, sorted
--   curriculum.check(cur [, fname])  cur, or an error naming fname if a method is missing
local curriculum = {}
local Curriculum = {}
Curriculum.__index = Curriculum

local KINDS = {adaptive = true, inverse = true, none = true, fixed = true}

function curriculum.new(o)
  iwm.check_options(o, {kind = "string?", disassembly_m = "number", margin_m = "number?",
                        up_threshold = "number?", down_threshold = "number?", up_step = "number?",
                        down_step = "number?", min_episodes = "integer?", start = "number?",
                        patience = "integer?"},
                    "curriculum.new")
  local kind = o.kind or "adaptive"
  if not KINDS[kind] then
    error(string.format("curriculum.new: unknown kind '%s' (expected adaptive, inverse, none or fixed)",
                        kind), 2)
  end
  if o.disassembly_m <= 0 then
    error(string.format("curriculum.new: disassembly_m must be > 0 (got %g)", o.disassembly_m), 2)
  end
  local self = setmetatable({
    kind = kind,
    upper = o.disassembly_m + (o.margin_m or 0.01),
    up_threshold = o.up_threshold or 0.8,
    down_threshold = o.down_threshold or 0.5,
    up_step = o.up_step or 0.1,
    down_step = o.down_step or 0.05,
    min_episodes = o.min_episodes or 10,
    patience = o.patience or 3,
    successes = 0, episodes = 0, total_episodes = 0, moves = 0, stalled = 0,
  }, Curriculum)
  if self.down_threshold > self.up_threshold then
    error("curriculum.new: down_threshold must be <= up_threshold", 2)
  end
  local start = o.start or ((kind == "adaptive") and 0 or 1)
  if start < 0 or start > 1 then
    error(string.format("curriculum.new: start must be in [0, 1] (got %g)", start), 2)
  end
  self.c = start * self.upper
  return self
end

function Curriculum:reset_range()
  if self.kind == "none" then return {disp_min = self.upper, disp_max = self.upper} end
  return {disp_min = self.c, disp_max = self.upper}
end

function Curriculum:level() return self.c / self.upper end

function Curriculum:record(success)
  if type(success) ~= "boolean" then
    error("Curriculum:record: success must be a boolean (got " .. type(success) .. ")", 2)
  end
  self.episodes = self.episodes + 1
  self.total_episodes = self.total_episodes + 1
  if success then self.successes = self.successes + 1 end
  if self.episodes < self.min_episodes then return false end
  local rate = self.successes / self.episodes
  self.last_rate = rate
  self.successes, self.episodes = 0, 0
  if self.kind ~= "adaptive" and self.kind ~= "inverse" then return false end
  local old = self.c
  if rate > self.up_threshold then
    self.c = math.min(self.upper, self.c + self.up_step * self.upper)
    self.stalled = 0
  elseif rate < self.down_threshold then
    self.c = math.max(0, self.c - self.down_step * self.upper)
    self.stalled = 0
  else
    self.stalled = (self.stalled or 0) + 1
    if (self.patience or 0) > 0 and self.stalled >= self.patience then
      self.c = math.min(self.upper, self.c + 0.5 * self.up_step * self.upper)
      self.stalled = 0
    end
  end
  if self.c ~= old then self.moves = self.moves + 1 end
  return self.c ~= old
end

function Curriculum:state()
  local t = {}
  for k, v in pairs(self) do t[k] = v end
  return t
end

-- ---- the registry of kinds ----
local registry = {}
local METHODS = {"reset_range", "record", "level", "state"}

function curriculum.check(cur, fname)
  fname = fname or "curriculum.check"
  if type(cur) ~= "table" then
    error(string.format("%s: a curriculum must be a table (got %s)", fname, type(cur)), 2)
  end
  for _, m in ipairs(METHODS) do
    if type(cur[m]) ~= "function" then
      error(string.format("%s: a curriculum needs a %s method (got %s)", fname, m, type(cur[m])), 2)
    end
  end
  return cur
end

function curriculum.register(kind, from_state)
  if type(kind) ~= "string" or not kind:match("^[%a_][%w_]*$") then
    error(string.format("curriculum.register: kind must be a name (got %s)", tostring(kind)), 2)
  end
  if type(from_state) ~= "function" then
    error(string.format("curriculum.register: from_state must be a function (got %s)",
                        type(from_state)), 2)
  end
  if registry[kind] and registry[kind] ~= from_state then
    error(string.format("curriculum.register: kind '%s' is already registered", kind), 2)
  end
  registry[kind] = from_state
end

function curriculum.kinds()
  local out = {}
  for k in pairs(registry) do out[#out + 1] = k end
  table.sort(out)
  return out
end

function curriculum.from_state(t)
  if type(t) ~= "table" or type(t.kind) ~= "string" then
    error("curriculum.from_state: not a curriculum state table (expected a table with a kind)", 2)
  end
  local from_state = registry[t.kind]
  if not from_state then
    error(string.format("curriculum.from_state: no curriculum kind '%s' is registered (registered: %s;"
                        .. " curriculum.register(kind, from_state) adds one)", t.kind,
                        table.concat(curriculum.kinds(), ", ")), 2)
  end
  return curriculum.check(from_state(t), "curriculum.from_state")
end

-- The built-in kinds: one rule, four starting points.
local function builtin_from_state(t)
  if type(t.c) ~= "number" or type(t.upper) ~= "number" or not KINDS[t.kind] then
    error("curriculum.from_state: not a curriculum state table", 3)
  end
  local self = setmetatable({}, Curriculum)
  for k, v in pairs(t) do self[k] = v end
  return self
end
for kind in pairs(KINDS) do curriculum.register(kind, builtin_from_state) end

function curriculum.set(ids, opts)
  local out = {}
  for _, a in ipairs(ids) do
    local o = {}
    for k, v in pairs(opts or {}) do o[k] = v end
    o.disassembly_m = a.disassembly_m or o.disassembly_m
    out[a.id] = curriculum.new(o)
  end
  return out
end

return curriculum
