-- Evaluation protocol: a checkpoint's success rate from the hardest reset (the full
-- initial-state distribution), planner in eval mode, per assembly of a split.
--   iwm scripts/evaluate.lua --checkpoint out/generalist/checkpoint --split test --episodes 100
--   iwm scripts/evaluate.lua --checkpoint out/specialist/checkpoint --ids 00001
-- Writes out/{report.json, success.csv, success.svg}.
local cli = require("iwm.cli")
local recipe = require("iwm.recipe")
local train = require("iwm.train")

local o = cli.parse(arg or {...}, {
  checkpoint = {"", "agent checkpoint directory (required)"},
  automate = {"", "AutoMate directory (default: our generated set)"},
  split = {"test", "train, test (the last 10 ids) or all"},
  ids = {"", "comma-separated ids (instead of --split)"},
  count = {0, "only the first N ids of the split"},
  episodes = {100, "episodes per assembly (the paper: 100)"},
  envs_per_assembly = {1, "parallel envs per assembly"},
  camera = {"default", "camera mount the agent was trained with: default, alt, or none"},
  seed = {1, "seed of the evaluation scenes"},
  out = {"out/evaluate", "output directory"},
}, "usage: iwm scripts/evaluate.lua --checkpoint DIR [flags]")
if o.checkpoint == "" then
  io.stderr:write("evaluate.lua: --checkpoint is required\n")
  os.exit(2)
end
iwm.set_seed(math.floor(o.seed))
local agent = recipe.load_agent(o.checkpoint, o.camera, "evaluate.lua")
local ids = recipe.list_flag(o.ids)
local set = recipe.assemblies{automate = o.automate, ids = #ids > 0 and ids or nil, split = o.split,
                              count = math.floor(o.count)}
local pool, layout = train.pool{assemblies = set, envs_per_assembly = math.floor(o.envs_per_assembly),
                                seed = math.floor(o.seed), camera = o.camera ~= "none" and o.camera or false}
print(string.format("evaluate: %s on %d assemblies, %d episodes each", o.checkpoint, #set, o.episodes))
local t0 = iwm.clock()
local eval = train.evaluate{pool = pool, layout = layout, agent = agent, episodes = math.floor(o.episodes)}
train.report(nil, eval, o.out, {script = "evaluate", checkpoint = o.checkpoint, split = o.split,
                                episodes = o.episodes, seed = o.seed, seconds = iwm.clock() - t0})
return eval
