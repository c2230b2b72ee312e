-- timeout: 300
-- A resumed run continues the uninterrupted one bit for bit: a toy specialist (depth camera
-- with sensor noise, demonstrations for the imitation term, the "table" socket filter, a
-- learning curve) trained to 512 env steps in one sitting and in two (256, then --resume to
-- 512) ends with byte-identical weights, optimiser state and replay buffer, and the same
-- episodes, evaluations and losses in its logs (log rows every 96 env steps: the first
-- sitting's closing row at 256 cuts an interval short, and the resume takes it back). A checkpoint due mid-episode waits for the
-- episode boundary; one taken mid-episode says so and resumes from fresh envs.
local T = require("iwm.test")
local plot = require("iwm.plot")
local train = require("iwm.train")

if not (iwm.sim and iwm.agent and iwm.render) then
  T.case("exact resume", function() T.skip("built without sim, agent or render") end)
  return T.run()
end

local TINY = "{mlp_dim=64, latent_dim=32, enc_dim=32, num_samples=32, num_elites=8, num_pi_trajs=4," ..
             " iterations=2, batch_size=16, seed_steps=64, threads=1, image_size=48}"
local root = T.tmpdir()

local function specialist(out, steps, extra)
  local cmd = string.format("'%s' '%s/scripts/specialist.lua' --steps %d --envs 2 --noise --socket-filter table "
                            .. "--agent '%s' --eval-episodes 1 --demos 2 --demo-cache '%s/demos' "
                            .. "--expert-episodes 0 --checkpoint-every 128 --log-every 96 --eval-every 256 "
                            .. "--curve-episodes 2 --out '%s' %s 2>&1",
                            arg[-1], iwm.root, steps, TINY, root, out, extra or "")
  local f = io.popen(cmd)
  local text = f:read("a")
  local ok = f:close()
  T.ok(ok, cmd .. "\n" .. text)
  return text
end

local function bytes(path)
  local f = assert(io.open(path, "rb"))
  local s = f:read("a")
  f:close()
  return s
end

-- The columns of a CSV file except those that time the run.
local function columns(path, skip)
  local t = plot.read_csv(path)
  local rows = {}
  for i, r in ipairs(t.rows) do
    rows[i] = {}
    for _, k in ipairs(t.header) do
      if not skip[k] then rows[i][#rows[i] + 1] = k .. "=" .. r[k] end
    end
  end
  return rows
end

local TIMING = {wall_s = true, plan_s = true, update_s = true, physics_s = true, render_s = true,
                lua_s = true, eval_s = true, steps_per_s = true}

T.case("two sittings end where one does, bit for bit", function()
  specialist(root .. "/one", 512)
  specialist(root .. "/two", 256)
  local st = iwm.json.read(root .. "/two/checkpoint/lua_state.json")
  T.eq(st.step, 256)
  T.eq(st.loop.exact, true, "256 env steps of 2 envs end both 128-step episodes")
  local text = specialist(root .. "/two", 512, "--resume '" .. root .. "/two/checkpoint'")
  T.ok(not text:find("out of step") and not text:find("mid%-episode"), text)
  for _, f in ipairs({"model.safetensors", "train_state.safetensors"}) do
    T.ok(bytes(root .. "/one/checkpoint/" .. f) == bytes(root .. "/two/checkpoint/" .. f),
         f .. " of the resumed run differs from the uninterrupted run's")
  end
  T.eq(bytes(root .. "/two/episodes.csv"), bytes(root .. "/one/episodes.csv"))
  T.eq(columns(root .. "/two/eval.csv", TIMING), columns(root .. "/one/eval.csv", TIMING))
  T.eq(columns(root .. "/two/train.csv", TIMING), columns(root .. "/one/train.csv", TIMING))
  T.eq(#plot.read_csv(root .. "/one/train.csv").rows, 6, "rows at 96, 192, 288, 384, 480 and 512")
  T.eq(#plot.read_csv(root .. "/one/eval.csv").rows, 3, "evaluations at 0, 256 and 512")
end)

-- train.run directly: 2 envs with 6-step episodes, a checkpoint due every 4 env steps.
local function toy(seed)
  local scene = iwm.sim.scene({timing = {episode_steps = 6}})
  return train.pool{assemblies = {iwm.sim.round_peg{clearance = 0.0005}}, envs_per_assembly = 2,
                    seed = seed, camera = false, scene = scene}
end
local function agent()
  return iwm.agent.new{preset = "1M", use_depth = false, mlp_dim = 32, latent_dim = 16, enc_dim = 16,
                       num_samples = 16, num_elites = 4, num_pi_trajs = 2, iterations = 1, batch_size = 4,
                       seed_steps = 8, seed = 2, threads = 1}
end

T.case("a checkpoint due mid-episode is written at the episode boundary", function()
  local out = root .. "/toy"
  local pool, layout = toy(4)
  local ag = agent()
  local s = train.run{pool = pool, layout = layout, agent = ag, steps = 18, out = out,
                      checkpoint_every = 4, seed_updates = 2}
  -- Due at env step 4 (pool step 2), written at 12 (pool step 6: both episodes ended), due
  -- again at 12 and 16, not written: 18 is mid-episode.
  local st = iwm.json.read(out .. "/checkpoint/lua_state.json")
  T.eq(st.step, 12)
  T.eq(st.loop.exact, true)
  T.eq(#st.loop.envs, 2)
  T.eq(s.loop.exact, false, "the loop's state at step 18 is mid-episode")
  T.eq(s.loop.in_step, true)
  -- A checkpoint of that state resumes from fresh envs and says so.
  train.checkpoint(out .. "/end", ag, {step = 18, loop = s.loop})
  local a2, step, cur, _, _, _, loop = train.resume(out .. "/end")
  T.eq(loop.exact, false)
  local p2, l2 = toy(4)
  local printed = {}
  local saved_print = print
  print = function(...) printed[#printed + 1] = table.concat({...}, " ") end
  local ok, err = pcall(train.run, {pool = p2, layout = l2, agent = a2, steps = 24, start_step = step,
                                    curriculum = cur, loop = loop})
  print = saved_print
  T.ok(ok, err)
  T.ok(table.concat(printed, "\n"):find("taken mid%-episode: this sitting starts from freshly reset envs, so it "
                                        .. "does not continue the earlier run bit for bit"), table.concat(printed, "\n"))
  -- A pool of another size (a resume with more envs) starts afresh too, and says why.
  local a3, _, _, _, _, _, exact = train.resume(out .. "/checkpoint")
  T.eq(exact.exact, true)
  local p3, l3 = train.pool{assemblies = {iwm.sim.round_peg{clearance = 0.0005}}, envs_per_assembly = 3,
                            seed = 4, camera = false, scene = iwm.sim.scene({timing = {episode_steps = 6}})}
  printed = {}
  print = function(...) printed[#printed + 1] = table.concat({...}, " ") end
  ok, err = pcall(train.run, {pool = p3, layout = l3, agent = a3, steps = 18, start_step = 12, loop = exact})
  print = saved_print
  T.ok(ok, err)
  T.ok(table.concat(printed, "\n"):find("the checkpoint's pool had 2 envs, this one has 3"), table.concat(printed, "\n"))
end)

T.run()
