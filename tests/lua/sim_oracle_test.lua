-- timeout: 300
-- The scripted oracle (knows the true socket pose) inserts a round peg of 0.5 mm radial
-- clearance from the hardest reset (plug 1 cm above the separation height, +-2 cm xy noise,
-- socket anywhere in its +-10 cm range) in >= 95% of 20 seeded trials.
local T = require("iwm.test")
local oracle = require("iwm.oracle")

T.case("oracle inserts the 0.5 mm round peg from the hardest reset", function()
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local n = 20
  local list = {}
  for i = 1, n do list[i] = peg end
  local pool = iwm.sim.pool{assemblies = list, seed = 2024}
  for i = 1, n do
    local r = pool:env(i):reset_spec()
    T.near(r.disp_min, r.hardest, 1e-12, "hardest reset")
  end
  pool:reset()
  local done, success, depth = {}, {}, {}
  local steps = iwm.sim.scene():get().timing.episode_steps
  for step = 1, steps do
    local states = {}
    for i = 1, n do states[i] = pool:env(i):state() end
    local _, terms = pool:step(oracle.actions(pool))
    for i = 1, n do
      if not done[i] then
        success[i] = terms.success_any[i]
        depth[i] = states[i].height
        if terms.done[i] then
          done[i] = true
          T.eq(terms.reason[i], "time_limit", "env " .. i .. " ended by " .. terms.reason[i])
        end
      end
    end
  end
  local ok, inserted = 0, 0
  for i = 1, n do
    if success[i] then ok = ok + 1 end
    if depth[i] < 0.002 then inserted = inserted + 1 end
  end
  print(string.format("oracle: %d/%d AutoMate successes, %d/%d within 2 mm of fully inserted",
                      ok, n, inserted, n))
  T.ok(ok >= 19, "success in >= 95% of trials")
  T.ok(inserted >= 19, "fully inserted in >= 95% of trials")
  T.eq(pool:divergences(), (function() local z = {} for i = 1, n do z[i] = 0 end return z end)())
end)

T.run()
