-- A specialist: one world model trained online on one assembly, with its per-assembly
-- curriculum, then evaluated from the hardest reset. Ends with a success-rate report
-- (table on stdout; report.json, success.csv, success.svg, training.svg, episodes.csv and a
-- full checkpoint in --out).
--   iwm scripts/specialist.lua                      generated assembly, short default run
--   iwm scripts/specialist.lua --automate ../shared/assets/automate --assembly 00015
--   iwm scripts/specialist.lua --resume out/specialist/checkpoint
local cli = require("iwm.cli")
local curriculum = require("iwm.curriculum")
local reward = require("iwm.reward")
local train = require("iwm.train")

local o = cli.parse(arg or {...}, {
  assembly = {"", "assembly id (default: the first id of the set)"},
  automate = {"", "AutoMate directory (default: our generated set)"},
  steps = {2000, "environment steps (all envs together; a specialist that inserts needs ~1e5+)"},
  envs = {4, "parallel envs"},
  preset = {"1M", "model size: 1M or 5M"},
  camera = {"default", "camera mount: default, alt, or none (blind)"},
  curriculum = {"adaptive", "adaptive, inverse or none"},
  eval_episodes = {8, "evaluation episodes"},
  seed_updates = {100, "gradient updates once the seed steps are collected"},
  utd = {0.25, "gradient updates per env step"},
  seed = {1, "seed"},
  out = {"out/specialist", "output directory"},
  resume = {"", "checkpoint directory to continue from"},
}, "usage: iwm scripts/specialist.lua [flags]")

iwm.set_seed(math.floor(o.seed))
local t0 = iwm.clock()
local set
if o.automate ~= "" then
  set = iwm.assets.load_automate(o.automate, o.assembly ~= "" and {o.assembly} or nil)
else
  set = iwm.assets.default_set(o.assembly ~= "" and {o.assembly} or nil)
end
local asm = set[1]
local info = asm:info()
print(string.format("specialist: assembly %s (%s), %d envs, %d steps, preset %s, camera %s, curriculum %s",
                    info.id, info.source or "?", o.envs, o.steps, o.preset, o.camera, o.curriculum))

local pool, layout = train.pool{assemblies = {asm}, envs_per_assembly = math.floor(o.envs),
                                seed = math.floor(o.seed), camera = o.camera ~= "none" and o.camera or false}
local agent, start_step, curricula
if o.resume ~= "" then
  agent, start_step, curricula = train.resume(o.resume)
  print(string.format("resumed from %s at step %d", o.resume, start_step))
else
  -- TD-MPC2's discount heuristic from the episode length (tdmpc2.md 1.1).
  local f = iwm.sim.scene():get().timing.episode_steps / 5
  agent = iwm.agent.new{preset = o.preset, use_depth = o.camera ~= "none", seed = math.floor(o.seed),
                        discount = math.max(0.95, math.min(0.995, (f - 1) / f)),
                        buffer_capacity = math.floor(o.steps) + 1024}
  curricula = {[info.id] = curriculum.new{kind = o.curriculum, disassembly_m = layout.disassembly[info.id]}}
end

local summary = train.run{pool = pool, layout = layout, agent = agent, steps = math.floor(o.steps),
                          start_step = start_step, reward = reward.composite{},
                          curriculum = curricula, utd = o.utd, out = o.out,
                          seed_updates = math.floor(o.seed_updates),
                          checkpoint_every = 2000}
train.checkpoint(o.out .. "/checkpoint", agent, {step = summary.steps, curricula = curricula})
local eval = train.evaluate{pool = pool, layout = layout, agent = agent,
                            episodes = math.floor(o.eval_episodes)}
train.report(summary, eval, o.out, {script = "specialist", assembly = info.id, preset = o.preset,
                                     camera = o.camera, curriculum = o.curriculum,
                                     steps = summary.steps, seed = o.seed,
                                     seconds = iwm.clock() - t0})
