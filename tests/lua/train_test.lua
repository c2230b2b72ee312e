-- timeout: 300
-- The training recipe end to end at toy size: pool -> agent -> curriculum -> checkpoint ->
-- resume -> evaluation -> report files. (Learning itself is proven by the agent's
-- learning test; this checks the loop's bookkeeping.)
local T = require("iwm.test")
local train = require("iwm.train")
local curriculum = require("iwm.curriculum")
local runlog = require("iwm.runlog")

local function tiny_agent()
  return iwm.agent.new{preset = "1M", use_depth = false, mlp_dim = 64, latent_dim = 32,
                       enc_dim = 32, num_samples = 32, num_elites = 8, num_pi_trajs = 4,
                       iterations = 2, batch_size = 16, seed_steps = 64,
                       buffer_capacity = 4096, seed = 3, threads = 1}
end

T.case("train, checkpoint, resume, evaluate, report", function()
  if not (iwm.sim and iwm.agent) then T.skip("built without sim or agent") end
  local peg = iwm.sim.round_peg{clearance = 0.0005}
  local pool, layout = train.pool{assemblies = {peg}, envs_per_assembly = 2, seed = 7,
                                  camera = false}
  T.eq(#layout.env_ids, 2)
  local id = layout.ids[1]
  T.ok(layout.disassembly[id] and layout.disassembly[id] > 0, "disassembly distance known")
  local agent = tiny_agent()
  local cur = {[id] = curriculum.new{disassembly_m = layout.disassembly[id], min_episodes = 2}}
  local out = T.tmpdir()
  local ended = 0
  local log = runlog.new{dir = out, label = "toy"}
  local evals = 0
  local summary = train.run{pool = pool, layout = layout, agent = agent, steps = 320,
                            curriculum = cur, utd = 0.5, seed_updates = 5, out = out, log = log,
                            log_every = 64, eval_every = 160,
                            on_eval = function(step)
                              evals = evals + 1
                              return {success_rate = 0.5, episodes = 4}
                            end,
                            on_episode = function() ended = ended + 1 end}
  T.eq(summary.steps, 320)
  T.eq(summary.episodes, 2, "two envs each finished one 128-step episode")
  T.eq(ended, 2)
  T.eq(cur[id].total_episodes, 2, "the curriculum saw both episodes")
  local info = agent:info()
  T.eq(info.env_steps, 320,
       "every step is a transition, the last of each episode included (to its final observation)")
  T.ok(info.updates >= 5, "updates ran after the seed steps")
  local csv = iwm.read_file(out .. "/episodes.csv")
  T.ok(csv:find("^episode,env_step"), "episodes.csv header")
  local eps = require("iwm.plot").read_csv(out .. "/episodes.csv").rows
  T.eq(#eps, 2)
  T.ok(tonumber(eps[1].step_limit_steps) ~= nil,
       "each episode counts its integrator step-limit steps: " .. tostring(eps[1].step_limit_steps))
  -- The run's logs: a diagnostics row every 64 env steps (the last one at the end), the
  -- evaluations with their intervals, and the plots.
  local plot = require("iwm.plot")
  local tr = plot.read_csv(out .. "/train.csv").rows
  T.eq(#tr, 5, "rows at 64, 128, 192, 256, 320 env steps")
  T.eq(tonumber(tr[5].env_step), 320)
  T.ok(tonumber(tr[5].updates) >= 5 and tonumber(tr[5].value_loss) > 0, "losses logged after updates")
  T.ok(tonumber(tr[5].plan_s) > 0 and tonumber(tr[5].physics_s) > 0, "time split logged")
  local ev = plot.read_csv(out .. "/eval.csv").rows
  T.eq(evals, 3, "at step 0 (the untrained agent), 160 and 320")
  T.eq(#ev, 3)
  T.eq(tonumber(ev[1].successes), 2)
  T.ok(tonumber(ev[1].ci_lo) < 0.5 and tonumber(ev[1].ci_hi) > 0.5, "Wilson interval around 0.5")
  for _, f in ipairs({"curve.svg", "curve_wall.svg", "training.svg", "losses.svg", "values.svg", "time.svg"}) do
    T.ok(iwm.read_file(out .. "/" .. f):find("<svg"), f)
  end
  -- A resumed run's log drops what came after its checkpoint.
  local again = runlog.new{dir = out, resume_step = 200}
  T.eq(#again.trains, 3)
  T.eq(#again.evals, 2)
  T.ok(again:wall_offset() > 0)

  train.checkpoint(out .. "/ckpt", agent, {step = summary.steps, curricula = cur})
  local agent2, step2, cur2 = train.resume(out .. "/ckpt")
  T.eq(step2, 320)
  T.eq(cur2[id]:level(), cur[id]:level())
  T.eq(agent2:info().updates, info.updates)

  local eval = train.evaluate{pool = pool, layout = layout, agent = agent2, episodes = 2}
  T.eq(eval.episodes, 2)
  T.eq(eval.per_assembly[id].episodes, 2)
  T.ok(eval.success_rate >= 0 and eval.success_rate <= 1)
  train.report(summary, eval, out, {test = true})
  local rep = iwm.json.read(out .. "/report.json")
  T.eq(rep.evaluation.episodes, 2)
  T.ok(iwm.read_file(out .. "/success.svg"):find("<svg"))
  T.fails(function() train.run{pool = pool, layout = layout, agent = agent, steps = 10, stpes = 1} end,
          "unknown option 'stpes'")
end)

-- Issue 18.1: the Lua state (lua_state.json) is part of the agent's commit, and one that
-- belongs to another save than agent.json is a named error, not a resume at the wrong step.
T.case("checkpoint: the Lua state and the agent state come from one save", function()
  if not iwm.agent then T.skip("built without agent") end
  local dir = T.tmpdir() .. "/ckpt"
  local a = tiny_agent()
  local prop = {}
  for i = 1, 24 do prop[i] = 0.01 * i end
  a:observe{obs = {prop = {prop}}, first = {true}}
  for _ = 1, 6 do a:observe{obs = {prop = {prop}}, action = {{0, 0, 0, 0, 0, 0}}, reward = {0.5}, first = {false}} end
  train.checkpoint(dir, a, {step = 6, curricula = {}})
  local b, step = train.resume(dir)
  T.eq(step, 6)
  T.eq(b:info().env_steps, 6)
  T.ok(iwm.read_file(dir .. "/manifest.json"):find("lua_state.json"), "the manifest covers the Lua state")
  local st = iwm.json.read(dir .. "/lua_state.json")
  st.agent_env_steps, st.step = 3, 3
  iwm.json.write(dir .. "/lua_state.json", st)
  T.fails(function() train.resume(dir) end, "lua_state.json' .*manifest")
  os.remove(dir .. "/manifest.json")  -- as an older checkpoint: the counters still tell
  T.fails(function() train.resume(dir) end,
          "train.resume: '.-lua_state.json' belongs to an agent at 3 env steps and 0 updates, but "
          .. "'.-agent.json' holds 6 and 0")
  st.agent_env_steps, st.step = 6, -1
  iwm.json.write(dir .. "/lua_state.json", st)
  T.fails(function() train.resume(dir) end, "key 'step' must be an integer >= 0")
  a:save(dir)
  T.ok(not io.open(dir .. "/lua_state.json"), "a save without it drops the old Lua state")
end)

-- Issue 18.7: --checkpoint-every 0 gave a raw Lua arithmetic error.
T.case("checkpoint_every = 0 means none during the run; bad intervals are named", function()
  if not iwm.sim then T.skip("built without sim") end
  local pool, layout = train.pool{assemblies = {iwm.sim.round_peg{}}, camera = false}
  local out = T.tmpdir()
  local s = train.run{pool = pool, layout = layout, agent = tiny_agent(), steps = 4, out = out,
                      checkpoint_every = 0, learn = false}
  T.eq(s.steps, 4)
  T.ok(not io.open(out .. "/checkpoint/agent.json"), "no checkpoint written")
  T.fails(function() train.run{pool = pool, layout = layout, agent = tiny_agent(), steps = 4,
                               out = out, checkpoint_every = -1} end, "checkpoint_every must be >= 0")
  T.fails(function() train.run{pool = pool, layout = layout, agent = tiny_agent(), steps = 4,
                               log_every = 0} end, "log_every must be >= 1")
end)

T.case("a pool's env count is bounded before anything is built", function()
  local peg = iwm.sim.round_peg{}
  local t0 = iwm.clock()
  T.fails(function() train.pool{assemblies = {peg}, envs_per_assembly = 1000000000, camera = false} end,
          "envs_per_assembly x #assemblies must be in 1..4096 %(got 1000000000 x 1%)")
  T.fails(function() train.pool{assemblies = {peg}, envs_per_assembly = 0, camera = false} end,
          "must be in 1..4096")
  T.fails(function() train.pool{assemblies = {}, camera = false} end, "got 1 x 0")
  T.ok(iwm.clock() - t0 < 1.0, "refused at once")
end)

T.run()
