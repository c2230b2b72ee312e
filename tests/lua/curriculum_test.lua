-- timeout: 60
local T = require("iwm.test")
local curriculum = require("iwm.curriculum")
local reward = require("iwm.reward")

T.case("adaptive curriculum climbs with success and falls with failure", function()
  local c = curriculum.new{disassembly_m = 0.02, min_episodes = 10}
  T.near(c.upper, 0.03, 1e-12)
  T.eq(c:reset_range(), {disp_min = 0, disp_max = c.upper})
  for _ = 1, 10 * 10 do c:record(true) end           -- ten batches at 100 % success
  T.near(c:level(), 1, 1e-9, "ten up-steps reach the hardest stage")
  for _ = 1, 10 do c:record(false) end
  T.near(c:level(), 0.95, 1e-9, "one down-step of B/20")
  for _ = 1, 10 do c:record(_ % 3 == 0) end         -- 30 %: below 0.5 -> down
  T.near(c:level(), 0.90, 1e-9)
  for i = 1, 10 do c:record(i <= 6) end              -- 60 %: in the band -> stays
  T.near(c:level(), 0.90, 1e-9)
  T.eq(c.last_rate, 0.6)
end)

T.case("a curriculum between its thresholds moves up after `patience` batches", function()
  -- AutoMate's rule leaves c where it is while 0.5 <= S <= 0.8: at a steady 70 % it would
  -- never reach harder resets. With patience = 3 it moves up half a step every 3 batches.
  local c = curriculum.new{disassembly_m = 0.02, min_episodes = 10}
  for _ = 1, 3 do
    for i = 1, 10 do c:record(i <= 7) end
  end
  T.near(c:level(), 0.05, 1e-9, "half an up-step after 3 batches at 70 %")
  for _ = 1, 9 do
    for i = 1, 10 do c:record(i <= 7) end
  end
  T.near(c:level(), 0.20, 1e-9, "and on, while it stays in the band")
  local automate = curriculum.new{disassembly_m = 0.02, min_episodes = 10, patience = 0}
  for _ = 1, 12 do
    for i = 1, 10 do automate:record(i <= 7) end
  end
  T.near(automate:level(), 0, 1e-12, "patience = 0 is AutoMate's rule: it never moves")
end)

T.case("kinds", function()
  local inv = curriculum.new{kind = "inverse", disassembly_m = 0.01, min_episodes = 2}
  T.near(inv:level(), 1, 1e-12)
  inv:record(false); inv:record(false)
  T.ok(inv:level() < 1, "inverse falls back when failing")
  local none = curriculum.new{kind = "none", disassembly_m = 0.01, min_episodes = 1}
  for _ = 1, 5 do none:record(false) end
  T.eq(none:reset_range().disp_min, none.upper)
  local fixed = curriculum.new{kind = "fixed", disassembly_m = 0.01, start = 0.5, min_episodes = 1}
  for _ = 1, 5 do fixed:record(true) end
  T.near(fixed:level(), 0.5, 1e-12)
  T.fails(function() curriculum.new{kind = "spiral", disassembly_m = 0.01} end, "unknown kind")
  T.fails(function() curriculum.new{disassembly_m = -1} end, "must be > 0")
  T.fails(function() curriculum.new{disassembly = 0.01} end, "unknown option 'disassembly'")
  T.fails(function() inv:record(1) end, "must be a boolean")
end)

T.case("state round trip and per-assembly sets", function()
  local set = curriculum.set({{id = "00001", disassembly_m = 0.01}, {id = "00002", disassembly_m = 0.03}},
                             {min_episodes = 1})
  set["00001"]:record(true)
  T.ok(set["00001"]:level() > 0 and set["00002"]:level() == 0, "assemblies move independently")
  local s = iwm.json.decode(iwm.json.encode(set["00001"]:state()))
  local back = curriculum.from_state(s)
  T.eq(back:level(), set["00001"]:level())
  T.eq(back:reset_range(), set["00001"]:reset_range())
  T.fails(function() curriculum.from_state({}) end, "not a curriculum state")
end)

T.case("composite reward", function()
  local r = reward.composite{distance = 1, imitation = 1, success = 10}
  local terms = {sdf_dist = {0.01, 0.001, 0.001, 0.001}, max_penetration = {0, 0, 0.0005, 0.002},
                 imitation = {0.5, 0.5, 0.5, 0.5}, success = {0, 1, 0, 0}}
  local r1 = r(terms, 1)
  T.near(r1, -math.log(0.01) + 0.5, 1e-12)
  local r2 = r(terms, 2)
  T.near(r2, -math.log(0.001) + 0.5 + 10, 1e-12)
  local r3 = r(terms, 3)
  T.near(r3, (1 - math.tanh(0.5)) * (-math.log(0.001) + 0.5), 1e-12)
  local r4, filtered = r(terms, 4, 1.25)
  T.eq(r4, 1.25); T.eq(filtered, true)
  T.ok(r2 > r1, "closer is better")
  T.near(reward.penetration_scale(0, 0.001), 1, 0)
  T.fails(function() reward.composite{distanse = 1} end, "unknown option 'distanse'")
  T.fails(function() r({sdf_dist = {0 / 0}}, 1) end, "NaN")
end)

T.run()
