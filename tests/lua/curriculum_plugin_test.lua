-- timeout: 60
-- Curricula as plug-ins: the registry of kinds behind curriculum.from_state (what
-- train.resume calls), and the example plug-in, success-rate-weighted sampling over levels.
local T = require("iwm.test")
local curriculum = require("iwm.curriculum")
local weighted = require("iwm.curriculum_weighted")

-- A simulated agent: succeeds always on the easiest bin, never on the hardest, half the
-- time in between (deterministically alternating).
local function drive(cur, n)
  local flip = false
  for _ = 1, n do
    local k = cur.current
    local success
    if k == 1 then success = true
    elseif k == cur.levels then success = false
    else flip = not flip; success = flip end
    cur:record(success)
  end
end

T.case("weighted sampling favours the bins the agent fails", function()
  local cur = weighted.new{disassembly_m = 0.02, levels = 3, min_episodes = 1, seed = 7}
  T.near(cur.upper, 0.03, 1e-12)
  local w0 = weighted.weights(cur)
  for k = 1, 3 do T.near(w0[k], 1 / 3, 1e-12, "no data: uniform") end
  drive(cur, 3000)
  local e = cur.episodes
  T.eq(e[1] + e[2] + e[3], 3000)
  T.ok(e[3] > e[2] and e[2] > e[1],
       string.format("episodes per bin follow the failure rate (got %d, %d, %d)", e[1], e[2], e[3]))
  -- The weights are floor + (1 - posterior mean), normalised.
  local w = weighted.weights(cur)
  local raw = {}
  for k = 1, 3 do raw[k] = 0.1 + 1 - (cur.successes[k] + 1) / (e[k] + 2) end
  local total = raw[1] + raw[2] + raw[3]
  for k = 1, 3 do T.near(w[k], raw[k] / total, 1e-12) end
  T.ok(w[1] > 0.02, "a solved bin keeps the floor's share")
  -- Each bin's reset range tiles [0, B].
  cur.current = 2
  T.eq(cur:reset_range(), {disp_min = 0.01, disp_max = 0.02})
  T.near(cur:level(), 0.5, 1e-12)
end)

T.case("a weighted curriculum resumes through the registry and draws on identically", function()
  local a = weighted.new{disassembly_m = 0.015, levels = 4, min_episodes = 2, seed = 11}
  drive(a, 37)
  local saved = iwm.json.decode(iwm.json.encode(a:state()))  -- as train.checkpoint writes it
  local b = curriculum.from_state(saved)
  T.eq(getmetatable(b), getmetatable(a), "the registered from_state built it")
  T.eq(b:reset_range(), a:reset_range())
  T.eq(b:level(), a:level())
  drive(a, 200)
  drive(b, 200)
  T.eq(b:state(), a:state(), "same draws after the resume (the generator is in the state)")
  T.fails(function() curriculum.from_state{kind = "weighted", upper = 1} end,
          "weighted.from_state: not a weighted curriculum state")
end)

T.case("an unregistered kind is a named error; the built-in kinds are registered", function()
  local err = T.fails(function() curriculum.from_state{kind = "spiral", c = 0} end,
                      "curriculum.from_state: no curriculum kind 'spiral' is registered")
  T.ok(err:find("weighted", 1, true) and err:find("adaptive", 1, true), "it lists the known kinds")
  T.fails(function() curriculum.from_state{c = 0} end, "curriculum.from_state: not a curriculum state")
  T.eq(curriculum.kinds(), {"adaptive", "fixed", "inverse", "none", "weighted"})
  local c = curriculum.new{disassembly_m = 0.01, min_episodes = 1}
  c:record(true)
  local back = curriculum.from_state(iwm.json.decode(iwm.json.encode(c:state())))
  T.eq(back:level(), c:level())
end)

T.case("any table with the four methods is a curriculum once its kind is registered", function()
  local Constant = {}
  Constant.__index = Constant
  function Constant:reset_range() return {disp_min = self.d, disp_max = self.d} end
  function Constant:record() self.n = self.n + 1; return false end
  function Constant:level() return 1 end
  function Constant:state() return {kind = "test_constant", d = self.d, n = self.n} end
  local function from_state(t) return setmetatable({d = t.d, n = t.n}, Constant) end
  curriculum.register("test_constant", from_state)
  curriculum.register("test_constant", from_state)  -- the same function again: allowed
  local cur = setmetatable({d = 0.004, n = 0}, Constant)
  cur:record(true)
  local back = curriculum.from_state(cur:state())
  T.eq(back:reset_range(), {disp_min = 0.004, disp_max = 0.004})
  T.eq(back.n, 1)
  T.fails(function() curriculum.register("test_constant", function() end) end,
          "curriculum.register: kind 'test_constant' is already registered")
  T.fails(function() curriculum.register("bad kind", from_state) end, "curriculum.register: kind must be a name")
  T.fails(function() curriculum.register("k", 3) end, "curriculum.register: from_state must be a function")
  curriculum.register("test_broken", function() return {reset_range = function() end} end)
  T.fails(function() curriculum.from_state{kind = "test_broken"} end,
          "curriculum.from_state: a curriculum needs a record method")
  T.fails(function() weighted.new{disassembly_m = 0.01, levles = 3} end, "unknown option 'levles'")
  T.fails(function() weighted.new{disassembly_m = 0.01, levels = 0} end, "weighted.new: levels must be")
  T.fails(function() weighted.new{disassembly_m = 0.01}:record(1) end, "must be a boolean")
end)

T.run()
