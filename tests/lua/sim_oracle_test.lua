-- timeout: 300
-- The scripted oracle (knows the true socket pose) inserts a round peg of 0.5 mm clearance from
-- the hardest reset (plug 1 cm above the separation height, +-2 cm xy noise, socket anywhere in
-- its +-10 cm range) in >= 95% of 20 seeded trials: the assets generator's round peg (mesh
-- SDFs), and the analytic round peg (exact SDFs, the contact model's reference).
local T = require("iwm.test")
local oracle = require("iwm.oracle")

local function run_oracle(peg, label)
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
  print(string.format("oracle %s: %d/%d AutoMate successes, %d/%d within 2 mm of fully inserted",
                      label, ok, n, inserted, n))
  T.ok(ok >= 19, "success in >= 95% of trials")
  T.ok(inserted >= 19, "fully inserted in >= 95% of trials")
  T.eq(pool:divergences(), (function() local z = {} for i = 1, n do z[i] = 0 end return z end)())
end

T.case("oracle inserts the generated 0.5 mm round peg from the hardest reset", function()
  if not iwm.assets then T.skip("built without the assets layer") end
  local list = iwm.assets.generate{seed = 5, count = 1, dir = T.tmpdir(), families = {"round"},
                                   min_clearance = 0.0005, max_clearance = 0.0005, chamfer = false}
  T.near(list[1]:info().clearance_m, 0.0005, 1e-5)
  run_oracle(iwm.sim.assembly(list[1]), "generated round peg")
end)

T.case("oracle inserts the analytic 0.5 mm round peg from the hardest reset", function()
  run_oracle(iwm.sim.round_peg{clearance = 0.0005}, "analytic round peg")
end)

T.run()
