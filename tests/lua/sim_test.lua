-- timeout: 240
-- iwm.sim: scene files, the pool's arrays and terms, reset control, determinism across thread
-- counts, and named errors for bad input.
local T = require("iwm.test")

local function flat_equal(a, b)
  if #a ~= #b then return false end
  for i = 1, #a do
    if string.format("%a", a[i]) ~= string.format("%a", b[i]) then return false end
  end
  return true
end

T.case("scene file loads with AutoMate defaults and rejects unknown keys", function()
  local s = iwm.sim.scene("scenes/automate.lua")
  local g = s:get()
  T.eq(g.timing.episode_steps, 128)
  T.near(g.timing.control_dt, 1 / 60, 1e-15)
  T.eq(g.controller.kp, {1000, 1000, 1000, 50, 50, 50})
  T.near(g.socket.z_offset, 0.1435, 1e-15)
  T.eq(g.integrator.kind, "cpodes")
  local o = iwm.sim.scene("scenes/automate.lua", {contact = {stiffness = 3000}}):get()
  T.eq(o.contact.stiffness, 3000)
  T.fails(function() iwm.sim.scene({contact = {stifness = 1}}) end,
          "section 'contact': unknown option 'stifness'")
  T.fails(function() iwm.sim.scene({contacts = {}}) end, "unknown option 'contacts'")
  T.fails(function() iwm.sim.scene({integrator = {max_step = 0.05}}) end, "max_step must be <= 0.005")
  T.fails(function() iwm.sim.scene({controller = {kp = {1, 2}}}) end, "'kp' must have 6 numbers")
  T.fails(function() iwm.sim.scene("/nonexistent/scene.lua") end, "cannot load scene file")
  T.fails(function() iwm.sim.scene({robot = {urdf = "/nonexistent.urdf"}}) end,
          "urdf: cannot read '/nonexistent.urdf'")
end)

T.case("a stalled integrator ends the episode with a reason, the pool goes on", function()
  -- No settle steps, so the reset itself does not integrate; then a limit of 2 step attempts
  -- per control step (a normal one takes 10-20) makes every step a stall.
  local scene = iwm.sim.scene({reset = {settle_steps = 0}, integrator = {max_steps_per_control = 2}})
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local pool = iwm.sim.pool{assemblies = {peg}, scene = scene, seed = 3}
  pool:reset()
  local _, terms = pool:step({0, 0, 0, 0, 0, 0})
  T.eq(terms.done, {true})
  T.eq(terms.diverged, {true})
  T.ok(terms.reason[1]:find("integrator stalled"), "reason names the stall: " .. tostring(terms.reason[1]))
  T.eq(pool:divergences()[1], 1)
  -- The default, integrator.step_limit_diverges = false: the same step goes on
  -- (error-controlled, in more CPodes calls) and only the stall guard could end it.
  local lenient = iwm.sim.scene({reset = {settle_steps = 0}, integrator = {accuracy = 1e-12}})
  local p3 = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}, scene = lenient, seed = 3}
  p3:reset()
  local _, t3 = p3:step({0, 0, 0, 0, 0, 0})
  T.eq(t3.diverged, {false})
  T.eq(p3:divergences()[1], 0)
  -- ... but each such control step is counted, per episode (issue 18: it printed only).
  T.eq(t3.step_limit_steps, {1})
  _, t3 = p3:step({0, 0, 0, 0, 0, 0})
  T.ok(t3.step_limit_steps[1] >= 1, "the count only grows within an episode")
  p3:reset()
  _, t3 = p3:step({0, 0, 0, 0, 0, 0})
  T.eq(t3.step_limit_steps, {1}, "the count restarts at the reset")
  local obs = pool:step({0, 0, 0, 0, 0, 0})
  T.eq(#obs, 24, "the pool keeps stepping after the stall")
  T.eq(pool:divergences()[1], 2)
  T.fails(function() iwm.sim.scene({integrator = {max_steps_per_control = 0}}) end,
          "max_steps_per_control must be >= 1")
  -- The default guard leaves normal steps alone.
  local ok_pool = iwm.sim.pool{assemblies = {peg}, seed = 3}
  ok_pool:reset()
  local _, t2 = ok_pool:step({0, 0, 0, 0, 0, 0})
  T.eq(t2.diverged, {false})
  T.eq(t2.step_limit_steps, {0})
end)

T.case("CPodes' internal step limit (mxstep): a divergence with its reason only when asked", function()
  -- An accuracy of 1e-12 makes CPodes crawl (as stiff contact does): 500 steps (mxstep) where
  -- 9 of max_step would do, under the stall guard's 5000 attempts. It printed "[CPODES ERROR]
  -- ... mxstep" and counted nothing.
  local scene = iwm.sim.scene({reset = {settle_steps = 0},
                               integrator = {accuracy = 1e-12, step_limit_diverges = true}})
  local pool = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}, scene = scene, seed = 3}
  pool:reset()
  local _, terms = pool:step({0, 0, 0, 0, 0, 0})
  T.eq(terms.diverged, {true})
  T.ok(terms.reason[1]:find("internal step limit %(CPodes mxstep, 500 steps%)"),
       "reason names the step limit: " .. tostring(terms.reason[1]))
  T.eq(pool:divergences()[1], 1)
  -- A 10 us step cap needs 1667 steps per control step: more than the limit by design, in
  -- several calls, not a divergence.
  local fine = iwm.sim.scene({reset = {settle_steps = 0}, integrator = {max_step = 1e-5}})
  local p2 = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}, scene = fine, seed = 3}
  p2:reset()
  local _, t2 = p2:step({0, 0, 0, 0, 0, 0})
  T.eq(t2.diverged, {false})
  T.eq(t2.step_limit_steps, {0}, "a long interval in several calls is not counted")
end)

T.case("pool steps, returns arrays and terms, resets on time limit", function()
  local scene = iwm.sim.scene({timing = {episode_steps = 5}})
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local pool = iwm.sim.pool{assemblies = {peg, peg}, scene = scene, seed = 3}
  T.eq(pool:size(), 2)
  local obs = pool:reset()
  T.eq(#obs, 48)
  local obs2, terms
  for i = 1, 5 do
    obs2, terms = pool:step({0, 0, -0.5, 0, 0, 0, 0.2, 0, 0, 0, 0, 0.1})
  end
  T.eq(#obs2, 48)
  T.eq(terms.done, {true, true})
  T.eq(terms.time_limit, {true, true})
  T.eq(terms.reason, {"time_limit", "time_limit"})
  for i = 1, 2 do
    T.ok(terms.sdf_dist[i] > 0.005, "plug is above the goal")
    T.ok(terms.max_penetration[i] >= 0)
    T.ok(not terms.success[i])
  end
  -- Observation layout: q(7), fingertip p(3) q(4), noisy socket p(3) q(4), goal - tip (3).
  local st = pool:env(1):state()
  T.eq(st.step, 0, "auto-reset after the time limit")
  for k = 1, 3 do T.near(obs2[7 + k], st.fingertip.p[k], 1e-12) end
  for k = 1, 3 do T.near(obs2[14 + k], st.socket.p[k], 0.002 + 1e-12) end
  local qn = 0
  for k = 1, 4 do qn = qn + obs2[17 + k] ^ 2 end
  T.near(qn, 1, 1e-9)
end)

T.case("the fingertip orientation is observed continuously (no sign flip at the task's pose)", function()
  -- A gripper pointing down has a world quaternion with w ~ 0: canonicalised to w >= 0 it
  -- reads (-1, 0, 0, 0.000) at one step and (+1, 0, 0, 0.001) the next. The default
  -- observation is relative to the nominal inserted orientation: w near 1, no jumps.
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local function quats(scene)
    local pool = iwm.sim.pool{assemblies = {peg, peg, peg, peg}, scene = scene, seed = 7}
    local out = {pool:reset()}
    local a = {}
    for i = 1, 24 do a[i] = (i % 6 >= 4 or i % 6 == 0) and 0.7 * math.sin(i) or 0.3 * math.cos(i) end
    for _ = 1, 20 do out[#out + 1] = pool:step(a) end
    return out
  end
  local function worst(obs_list)
    local jump, wmin = 0, 1
    for t = 2, #obs_list do
      for e = 0, 3 do
        local d = 0
        for k = 11, 14 do d = d + (obs_list[t][e * 24 + k] - obs_list[t - 1][e * 24 + k]) ^ 2 end
        jump = math.max(jump, math.sqrt(d))
        wmin = math.min(wmin, obs_list[t][e * 24 + 14])
      end
    end
    return jump, wmin
  end
  local jump, wmin = worst(quats(nil))
  T.ok(jump < 0.05, "relative quaternion moves by at most 0.05 per step (got " .. jump .. ")")
  T.ok(wmin > 0.95, "relative quaternion stays near identity (w >= 0.95, got " .. wmin .. ")")
  local wjump = worst(quats(iwm.sim.scene({observation = {rotation = "world"}})))
  T.ok(wjump > 1, "the world quaternion does flip sign here (jump " .. wjump .. ")")
  T.fails(function() iwm.sim.scene({observation = {rotation = "euler"}}) end,
          "observation.rotation must be 'relative' or 'world'")
end)

T.case("socket_filter: none is the per-step noise as before, mean is the scene option", function()
  T.eq(iwm.sim.scene():get().observation.socket_filter, "none", "AutoMate's behaviour by default")
  T.eq(iwm.sim.scene("scenes/automate.lua"):get().observation.socket_filter, "none")
  local mean = iwm.sim.scene({observation = {socket_filter = "mean"}})
  T.eq(mean:get().observation.socket_filter, "mean")
  T.fails(function() iwm.sim.scene({observation = {socket_filter = "median"}}) end,
          "observation.socket_filter must be 'none', 'mean' or 'table' %(got 'median'%)")
  -- The noisy socket pose (obs 15..21) of the first 3 steps, seed 3, as the build before the
  -- filter existed (commit a0cc479) wrote it: "none" leaves it bit for bit.
  local before = {
    {0x1.b1f7b181f1c7p-2, -0x1.c40a2dda3d1b5p-5, 0x1.24ff104b494f5p-3, -0x1.a4638af3d7457p-8,
     -0x1.3a61d90ad0bd7p-5, -0x1.aae69749c01bbp-6, 0x1.ff703629097fap-1},
    {0x1.b292f01c03f39p-2, -0x1.c80ec355e1abfp-5, 0x1.259ff56469dd8p-3, -0x1.54878a06c196dp-7,
     0x1.091d2f1cf34d2p-8, -0x1.d6445f5c43bc3p-7, 0x1.ffea599fa7ecep-1},
    {0x1.b399f58e75a6ep-2, -0x1.cdcb500ab26b9p-5, 0x1.224c198ab172p-3, 0x1.724bec4ff3aeep-7,
     -0x1.fef7aa02a3a6ap-6, 0x1.64e1d5ff77f98p-5, 0x1.ff3b5c8af2d26p-1},
  }
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local function socket_obs(scene)
    local pool = iwm.sim.pool{assemblies = {peg}, seed = 3, scene = scene}
    local out = {[0] = table.move(pool:reset(), 15, 21, 1, {})}
    for t = 1, 3 do
      local obs = pool:step({0, 0, 0, 0, 0, 0})
      out[t] = table.move(obs, 15, 21, 1, {})
    end
    return out
  end
  local none = socket_obs(nil)
  for t = 1, 3 do T.ok(flat_equal(none[t], before[t]), "step " .. t .. " as before the filter") end
  local m = socket_obs(mean)
  T.ok(flat_equal(m[0], none[0]), "the first sample after reset is itself")
  T.ok(not flat_equal(m[3], before[3]), "mean differs once there are several samples")
  -- After 3 steps: the mean of the 4 position samples (reset and 3 steps) of the same noise.
  for k = 1, 3 do
    T.near(m[3][k], (none[0][k] + before[1][k] + before[2][k] + before[3][k]) / 4, 1e-15)
  end
end)

-- Issue 18.7: an env view kept its pool alive, so it still worked after pool:close().
T.case("an env of a closed pool is a named error; an open pool outlives the collector", function()
  local pool = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}, seed = 1}
  local env = pool:env(1)
  pool:reset()
  T.ok(env:state().step ~= nil)
  pool:close()
  T.fails(function() env:state() end, "env:state: the pool of this env was closed")
  T.fails(function() env:set_reset{disp_min = 0.01, disp_max = 0.01} end,
          "env:set_reset: the pool of this env was closed")
  T.fails(function() env:set_seed(1) end, "env:set_seed: the pool of this env was closed")
  T.fails(function() env:reset_spec() end, "env:reset_spec: the pool of this env was closed")
  T.fails(function() pool:step({0, 0, 0, 0, 0, 0}) end, "was closed")
  -- A view alone keeps its (unclosed) pool: the pool's userdata is the view's user value.
  local orphan = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}, seed = 2}:env(1)
  collectgarbage("collect")
  collectgarbage("collect")
  T.ok(orphan:reset_spec().hardest > 0, "the view still reaches its pool")
end)

T.case("set_reset controls the displacement; the hardest is the default", function()
  local peg = iwm.sim.round_peg{clearance = 0.0005, hole_depth = 0.02}
  local pool = iwm.sim.pool{assemblies = {peg}, seed = 1}
  local env = pool:env(1)
  local r = env:reset_spec()
  T.near(r.disp_max, 0.03, 1e-12)
  T.near(r.hardest, 0.03, 1e-12)
  env:set_reset{disp_min = 0.005, disp_max = 0.005}
  pool:reset()
  local st = env:state()
  T.near(st.initial_disp, 0.005, 1e-12)
  T.near(st.height, 0.005, 1e-3)
  T.fails(function() env:set_reset{disp_min = 0.02, disp_max = 0.01} end, "disp_min must be <= disp_max")
  T.fails(function() env:set_reset{disp = 1} end, "unknown option 'disp'")
end)

T.case("bad actions give named errors and leave the pool usable", function()
  local peg = iwm.sim.round_peg{}
  local pool = iwm.sim.pool{assemblies = {peg}, seed = 2}
  pool:reset()
  T.fails(function() pool:step({0, 0, 0}) end, "actions must have 6 values")
  T.fails(function() pool:step({0, 0, 0 / 0, 0, 0, 0}) end, "action 3 of env 1 is not finite")
  T.fails(function() pool:step({0, 0, 0, 0, 1.5, 0}) end, "action 5 of env 1 is out of range")
  T.fails(function() pool:step("x") end, "actions must be a table")
  T.fails(function() pool:step({{0, 0, 0, 0, 0}}) end, "actions of env 1 must have 6 values")
  T.fails(function() pool:env(2) end, "index out of range")
  T.fails(function() iwm.sim.pool{assemblies = {}} end, "1..4096 assemblies")
  T.fails(function() iwm.sim.pool{assemblies = {1}} end, "expected an iwm.sim Assembly")
  T.fails(function() iwm.sim.pool{assemblies = {peg}, sed = 1} end, "unknown option 'sed'")
  T.fails(function() iwm.sim.round_peg{clearance = 0.01} end, "clearance must be in")
  local obs, terms = pool:step({{0, 0, 0, 0, 0, 0}})
  T.eq(#obs, 24)
  T.eq(terms.done, {false})
end)

T.case("same seed, same trajectory bit for bit on 1 and 2 threads", function()
  local peg = iwm.sim.round_peg{}
  local function run(threads)
    iwm.set_threads(threads)
    local pool = iwm.sim.pool{assemblies = {peg, peg, peg}, seed = 42}
    local trace = pool:reset()
    local rng = 12345
    for step = 1, 12 do
      local a = {}
      for k = 1, 18 do
        rng = (rng * 1103515245 + 12345) % 2147483648
        a[k] = (rng / 2147483648) * 2 - 1
      end
      local obs, terms = pool:step(a)
      for k = 1, #obs do trace[#trace + 1] = obs[k] end
      for k = 1, 3 do trace[#trace + 1] = terms.sdf_dist[k] end
    end
    return trace
  end
  local threads = iwm.threads()
  local a = run(1)
  local b = run(2)
  local c = run(1)
  iwm.set_threads(threads)
  T.ok(flat_equal(a, c), "repeatable on 1 thread")
  T.ok(flat_equal(a, b), "1 and 2 threads agree")
end)

T.case("demos: generate, save, load, and feed the imitation term", function()
  local peg = iwm.sim.round_peg{}
  local demos = iwm.sim.generate_demos(peg, 2, {seed = 4, progress = false})
  T.eq(demos:count(), 2)
  T.eq(demos:length(), 181)
  local path = T.tmpdir() .. "/demos.safetensors"
  demos:save(path)
  local back = iwm.sim.load_demos(path)
  T.eq(back:path(2), demos:path(2))
  local p = back:path(1)
  T.near(p[#p], 0, 0.002, "assembly order ends at the inserted pose")
  local pool = iwm.sim.pool{assemblies = {peg}, seed = 1, demos = back}
  pool:reset()
  local _, terms = pool:step({0, 0, -1, 0, 0, 0})
  T.ok(terms.imitation[1] > 0, "imitation term with demos")
  local plain = iwm.sim.pool{assemblies = {peg}, seed = 1}
  plain:reset()
  local _, t2 = plain:step({0, 0, -1, 0, 0, 0})
  T.eq(t2.imitation[1], 0)
  T.fails(function() iwm.sim.generate_demos(peg, 0) end, "n must be in 1..100000")
  T.fails(function() iwm.sim.load_demos("/nonexistent.safetensors") end, "nonexistent")
end)

T.case("camera: the pool renders each env's wrist depth image; cam:render(env) agrees", function()
  if not iwm.render then T.skip("built without the render layer") end
  local cam = iwm.render.camera{mount = "default", noise = false}
  local peg = iwm.sim.round_peg{}
  local pool = iwm.sim.pool{assemblies = {peg, peg}, seed = 5}
  pool:set_camera(cam)
  pool:reset()
  local w, h = cam:width(), cam:height()
  local d = pool:depth()
  T.eq(#d, 2 * w * h)
  local img = pool:depth_image(2)
  local s = img:stats()
  T.ok(s.valid > 0.5 * w * h, "most pixels see the scene (" .. s.valid .. ")")
  T.ok(s.min > 0.03 and s.max < 1.0, "depths within the sensor range")
  local direct = cam:render(pool:env(2))
  T.eq(direct:to_table(), img:to_table(), "pool image equals a direct render")
  pool:step({0, 0, -1, 0, 0, 0, 0, 0, -1, 0, 0, 0})
  T.ok(pool:depth_image(1):stats().mean < s.mean + 0.01, "the view follows the hand")
  T.fails(function() pool:depth_image(3) end, "index out of range")
  pool:set_camera(nil)
  T.fails(function() pool:depth() end, "no camera")
end)

T.case("an ended episode's final observation and depth image are kept past the auto-reset", function()
  if not iwm.render then T.skip("built without the render layer") end
  local cam = iwm.render.camera{mount = "default", noise = false}
  local peg = iwm.sim.round_peg{}
  -- Two pools with the same seed and actions: a ends after 3 steps, b runs on. b's state after
  -- step 3 is a's final state.
  local a = iwm.sim.pool{assemblies = {peg, peg}, seed = 9,
                         scene = iwm.sim.scene({timing = {episode_steps = 3}})}
  local b = iwm.sim.pool{assemblies = {peg, peg}, seed = 9,
                         scene = iwm.sim.scene({timing = {episode_steps = 5}})}
  a:set_camera(cam)
  b:set_camera(cam)
  a:reset()
  b:reset()
  local act = {0, 0, -1, 0.3, 0, 0, 0.5, 0, -0.5, 0, 0, -0.2}
  local terms, obs_b
  for _ = 1, 3 do
    _, terms = a:step(act)
    obs_b = b:step(act)
  end
  T.eq(terms.done, {true, true})
  T.eq(a:final_obs(), obs_b, "final observations equal the still running twin's")
  local fo2 = a:final_obs({2})
  T.eq(#fo2, 24)
  for k = 1, 24 do T.eq(fo2[k], obs_b[24 + k]) end
  local fd, db = a:final_depth(), b:depth()
  T.eq(fd:shape(), {2, cam:width() * cam:height()})
  T.eq(fd:totable(), db:totable(), "final images equal the twin's current images")
  local fd2 = a:final_depth({2})
  T.eq(fd2:shape(), {1, cam:width() * cam:height()})
  T.eq(a:depth_image(1):to_table(), cam:render(a:env(1)):to_table(),
       "the current image is the new episode's")
  T.fails(function() a:final_obs({3}) end, "env index out of range")
  T.fails(function() a:final_depth({0}) end, "env index out of range")
end)

-- Issue 18.3: stepping a pool that was never reset crashed in ImitationWindow::Push.
T.case("step and step_targets before the first reset are named errors", function()
  local pool = iwm.sim.pool{assemblies = {iwm.sim.round_peg{}}}
  T.fails(function() pool:step{0, 0, 0, 0, 0, 0} end, "pool:step: the pool was never reset")
  T.fails(function() pool:step_targets{0, 0, 0.5, 0, 0, 0, 1} end,
          "pool:step_targets: the pool was never reset")
  pool:reset()
  T.eq(#pool:step{0, 0, 0, 0, 0, 0}, 24)
end)

T.case("reset records replay each env's episode start bit for bit, camera noise included", function()
  -- Episodes of 3 steps with a curriculum-like change of the reset range after the first:
  -- the records keep the range each reset used, and a second pool of another seed, replayed
  -- from them, observes, renders and steps exactly as the first.
  local scene = iwm.sim.scene({timing = {episode_steps = 3}, observation = {socket_filter = "table"}})
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local function make(seed)
    local pool = iwm.sim.pool{assemblies = {peg, peg}, scene = scene, seed = seed}
    if iwm.render then
      pool:set_camera(iwm.render.camera{mount = "default", width = 24, height = 24,
                                        noise = {random_dropout = 0.2}})
    end
    return pool
  end
  local a = make(5)
  a:reset()
  local act = {0, 0, -0.5, 0, 0, 0.1, 0.2, 0, 0, 0, 0, 0.1}
  for _ = 1, 2 do a:step(act) end
  local _, terms = a:step(act)  -- both episodes end and reset
  T.eq(terms.done, {true, true})
  a:env(2):set_reset{disp_min = 0.01, disp_max = 0.02}  -- as a curriculum moves after the end
  local recs = iwm.json.decode(iwm.json.encode(a:reset_records()))  -- plain values, as in a checkpoint
  T.eq(#recs, 2)
  T.eq(type(recs[1].rng), "string")
  T.eq(recs[2].disp_min, -1, "the range the reset used, not the one set after")
  T.eq(recs[1].camera_rng ~= nil, iwm.render ~= nil)
  local b = make(99)
  local obs_b = b:replay_resets(recs)
  T.eq(obs_b, a:obs(), "the same first observation")
  if iwm.render then T.eq(b:depth():totable(), a:depth():totable(), "the same first image") end
  T.eq(b:env(2):reset_spec(), a:env(1):reset_spec(), "replaying sets the record's range (the default)")
  b:env(2):set_reset{disp_min = 0.01, disp_max = 0.02}
  for k = 1, 4 do  -- through the next auto-reset (from the new range)
    local oa, ta = a:step(act)
    local ob, tb = b:step(act)
    T.eq(ob, oa, "step " .. k .. ": the same observation")
    T.eq(tb.sdf_dist, ta.sdf_dist)
    if iwm.render then T.eq(b:depth():totable(), a:depth():totable(), "step " .. k .. ": the same image") end
  end
  -- Without a replay the other seed's pool starts elsewhere (the check can fail).
  local c = make(99)
  T.ok(not pcall(T.eq, c:reset(), make(5):reset()), "seeds 5 and 99 start differently")

  -- Bad records: named errors, and no env's reset range changes.
  T.fails(function() b:replay_resets({recs[1]}) end,
          "pool:replay_resets: 1 records for a pool of 2 envs %(expected one per env%)")
  T.fails(function() b:replay_resets(3) end, "pool:replay_resets: records must be a table")
  local bad = iwm.json.decode(iwm.json.encode(recs))
  bad[2].rng = "zz"
  T.fails(function() b:replay_resets(bad) end, "Rng state: malformed state string %(got 'zz'")
  bad = iwm.json.decode(iwm.json.encode(recs))
  bad[2].disp_max = 0.9
  local before = b:env(1):reset_spec()
  T.fails(function() b:replay_resets(bad) end, "disp_max must be <= 0.5 m %(got 0.9%)")
  T.eq(b:env(1):reset_spec(), before, "a bad record leaves every env's range as it was")
  bad = iwm.json.decode(iwm.json.encode(recs))
  bad[1].seed = 3
  T.fails(function() b:replay_resets(bad) end, "pool:replay_resets: record 1: unknown option .seed.")
  if iwm.render then
    bad = iwm.json.decode(iwm.json.encode(recs))
    bad[1].camera_rng = nil
    T.fails(function() b:replay_resets(bad) end, "record 1 has no camera stream, but this pool renders")
  end
end)

T.case("round_peg sizes are bounded before allocation", function()
  -- hole_radius = 10 once built 2 GB of sample points in 12 s.
  local t0 = iwm.clock()
  T.fails(function() iwm.sim.round_peg{hole_radius = 10} end, "hole_radius must be in %(0, socket_half_width")
  T.fails(function() iwm.sim.round_peg{hole_radius = 0.019, clearance = 0.0005, point_pitch = 0.00011} end,
          "plug sample points .* at most 200000")
  T.fails(function() iwm.sim.round_peg{plug_length = 5} end, "at most 0.5 m")
  T.ok(iwm.clock() - t0 < 1.0, "the errors come before any allocation")
  T.ok(iwm.sim.round_peg{hole_radius = 0.019, clearance = 0.0005}, "a wide peg within the block builds")
end)

T.run()
