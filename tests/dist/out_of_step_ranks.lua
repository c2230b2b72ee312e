-- Three ranks whose envs are never in step (episodes of 5, 7 and 9 steps, one env each):
-- every rank must decide alike, at every due checkpoint, whether to write it now (envs out
-- of step: at once, not exact) or wait for an episode boundary (envs in step). A rank that
-- decided otherwise than the others would write a different list of checkpoints and then
-- call its collectives out of order (the job hangs: mpi_run.sh kills it). Run as
--   mpirun -np 3 --oversubscribe iwm tests/dist/out_of_step_ranks.lua
local train = require("iwm.train")
local rank, size = iwm.dist.rank(), iwm.dist.size()
local scene = iwm.sim.scene({timing = {episode_steps = 5 + 2 * rank}})
local pool, layout = train.pool{assemblies = {iwm.sim.round_peg{clearance = 0.0005}}, seed = 3 + rank,
                                camera = false, scene = scene}
local agent = iwm.agent.new{preset = "1M", use_depth = false, mlp_dim = 16, latent_dim = 8, enc_dim = 16,
                            num_samples = 8, num_elites = 2, num_pi_trajs = 1, iterations = 1,
                            batch_size = 2, seed_steps = 1000, threads = 1, seed = 1}
local out = (os.getenv("IWM_TEST_TMP") or "/tmp") .. "/out_of_step_ranks"
if rank == 0 then os.execute("rm -rf '" .. out .. "' && mkdir -p '" .. out .. "'") end
iwm.dist.barrier()
local written = {}
local save = train.checkpoint
train.checkpoint = function(dir, a, st)
  written[#written + 1] = string.format("%d%s", st.step, st.loop.exact and "e" or "i")
  return save(dir, a, st)
end
train.run{pool = pool, layout = layout, agent = agent, steps = 60, out = out, checkpoint_every = 2,
          learn = false, log_every = 7}
train.checkpoint = save
local mine = table.concat(written, ",")
local all = iwm.dist.gather(mine, 0)
if rank == 0 then
  for r = 2, size do
    assert(all[r] == all[1], string.format("rank %d wrote checkpoints %s, rank 0 %s", r - 1, all[r], all[1]))
  end
  -- Steps 1-4 are in step (every env at step t of its first episode): the checkpoint due at
  -- 2 waits; from step 5 on the envs are out of step and every due checkpoint is written.
  assert(written[1] == "5i", "first checkpoint " .. tostring(written[1]) .. " (expected 5i: written "
                             .. "once the envs fell out of step)")
  assert(#written >= 25, "only " .. #written .. " checkpoints: " .. mine)
  print(string.format("out_of_step_ranks: %d ranks wrote the same %d checkpoints: %s", size, #written, mine))
end
