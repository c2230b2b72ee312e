-- The training run that kill_test.lua kills: a toy agent on a round peg, resumed from
-- OUT/checkpoint when one exists, checkpointing every 16 env steps (episodes of 8 steps on
-- 2 envs: every checkpoint falls on an episode boundary and resumes exactly), logging to OUT.
--   iwm tests/lua/kill_child.lua OUT STEPS
local train = require("iwm.train")
local curriculum = require("iwm.curriculum")
local runlog = require("iwm.runlog")

local out, steps = arg[1], math.tointeger(tonumber(arg[2]))
local ckpt = out .. "/checkpoint"
local pool, layout = train.pool{assemblies = {iwm.sim.round_peg{clearance = 0.0005}},
                                envs_per_assembly = 2, seed = 7, camera = false,
                                scene = iwm.sim.scene({timing = {episode_steps = 8}})}
local id = layout.ids[1]
local ok, agent, start, cur, _, _, _, loop = pcall(train.resume, ckpt)
if not ok then
  if not tostring(agent):find("holds no checkpoint") then error(agent, 0) end
  -- Wide layers so that a checkpoint (about 20 MB with the optimiser) takes a while to write.
  agent = iwm.agent.new{preset = "1M", use_depth = false, mlp_dim = 512, latent_dim = 64,
                        enc_dim = 256, num_samples = 32, num_elites = 8, num_pi_trajs = 4,
                        iterations = 1, batch_size = 8, seed_steps = 32, buffer_capacity = 8192,
                        seed = 3, threads = 1}
  start, cur = 0, {[id] = curriculum.new{disassembly_m = layout.disassembly[id], min_episodes = 2}}
end
local log = runlog.new{dir = out, resume_step = start, label = "kill"}
local summary = train.run{pool = pool, layout = layout, agent = agent, steps = steps,
                          start_step = start, curriculum = cur, utd = 0.5, seed_updates = 4,
                          out = out, checkpoint_every = 16, log = log, log_every = 16, loop = loop}
train.checkpoint(ckpt, agent, {step = summary.steps, curricula = cur, loop = summary.loop})
print("finished at step " .. summary.steps)
