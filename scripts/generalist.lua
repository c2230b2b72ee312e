-- A generalist: one world model trained online on many assemblies at once, one env per
-- assembly (the paper's setup: no object id, vision alone tells the assemblies apart), each
-- assembly with its own curriculum. Evaluated from the hardest reset on the assemblies it
-- trained on (seen) and zero-shot on the held-out test split (the last 10 ids, unseen).
--   iwm scripts/generalist.lua                       first 10 train ids of our generated set
--   iwm scripts/generalist.lua --count 90 --automate ../shared/assets/automate --preset 5M
--   iwm scripts/generalist.lua --resume out/generalist/checkpoint
-- Writes out/{report.json, train/, test/, episodes.csv, checkpoint}.
local cli = require("iwm.cli")
local recipe = require("iwm.recipe")

local o = cli.parse(arg or {...}, recipe.flags{
  count = {10, "train on the first N ids of the train split (the paper: 90)"},
  ids = {"", "comma-separated training ids (instead of --count)"},
  envs_per_assembly = {1, "envs per assembly (the paper: 1)"},
  test_count = {10, "held-out assemblies evaluated zero-shot (0: none)"},
  out = {"out/generalist", "output directory"},
}, "usage: iwm scripts/generalist.lua [flags]")

iwm.set_seed(math.floor(o.seed))
local ids = recipe.list_flag(o.ids)
local set, splits = recipe.assemblies{automate = o.automate, ids = #ids > 0 and ids or nil,
                                      split = "train", count = math.floor(o.count)}
local r = recipe.options(o, set)
r.envs_per_assembly = math.floor(o.envs_per_assembly)
r.script = "generalist"
r.eval_order = {"train", "test"}
if o.test_count > 0 then
  r.eval_sets.test = recipe.assemblies{automate = o.automate, split = "test", count = math.floor(o.test_count)}
end
recipe.print_header(r, "generalist")
local res = recipe.run(r)
local train_ids = {}
for i, a in ipairs(set) do train_ids[i] = a:info().id end
recipe.report(res, o.out, {script = "generalist", train_ids = train_ids, test_ids = splits.test,
                           preset = o.preset, camera = o.camera, curriculum = o.curriculum,
                           steps = res.summary.steps, seed = o.seed, seconds = res.summary.seconds})
return res
