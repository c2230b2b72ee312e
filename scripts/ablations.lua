-- The paper's ablations, each a full training run from the same seed, compared on the
-- success rate from the hardest reset: blind (no camera), the alternative wrist-camera
-- mount, no curriculum, the inverse curriculum, and expert demonstrations: "expert" stores
-- --expert-rollouts scripted-expert rollouts per assembly (the paper: 100 rollouts of trained
-- specialists; ours: --expert, iwm.oracle's strategy) and "no_expert" none at all (pure
-- online RL; the default recipe stores 4 per env and pretrains on them).
--   iwm scripts/ablations.lua                                  specialist on a generated assembly
--   iwm scripts/ablations.lua --mode generalist --count 10 --variants default,blind
-- Writes out/<variant>/... for each run and out/ablations.{csv,json,svg}.
local cli = require("iwm.cli")
local plot = require("iwm.plot")
local recipe = require("iwm.recipe")
local train = require("iwm.train")

local VARIANTS = {
  default = {},
  blind = {camera = "none"},
  alt_camera = {camera = "alt"},
  no_curriculum = {curriculum = "none"},
  inverse_curriculum = {curriculum = "inverse"},
  expert = {expert = true},
  no_expert = {no_expert = true},
}
local ORDER = {"default", "blind", "alt_camera", "no_curriculum", "inverse_curriculum", "expert",
               "no_expert"}

local o = cli.parse(arg or {...}, recipe.flags{
  mode = {"specialist", "specialist (one assembly) or generalist (many, one env each)"},
  variants = {table.concat(ORDER, ","), "comma-separated variants: " .. table.concat(ORDER, ", ")},
  assembly = {"", "specialist mode: assembly id (default: the first of the set)"},
  envs = {4, "specialist mode: parallel envs"},
  count = {10, "generalist mode: the first N train ids"},
  expert_rollouts = {100, "expert variant: scripted-expert rollouts per assembly"},
  out = {"out/ablations", "output directory"},
}, "usage: iwm scripts/ablations.lua [flags]")

local variants = recipe.list_flag(o.variants)
for _, v in ipairs(variants) do
  if not VARIANTS[v] then
    io.stderr:write(string.format("ablations.lua: unknown variant '%s' (expected %s)\n", v,
                                  table.concat(ORDER, ", ")))
    os.exit(2)
  end
end
if o.mode ~= "specialist" and o.mode ~= "generalist" then
  io.stderr:write("ablations.lua: --mode must be specialist or generalist\n")
  os.exit(2)
end

local set, test
if o.mode == "specialist" then
  set = recipe.assemblies{automate = o.automate, ids = o.assembly ~= "" and {o.assembly} or nil,
                          split = "all", count = 1}
else
  set = recipe.assemblies{automate = o.automate, split = "train", count = math.floor(o.count)}
  test = recipe.assemblies{automate = o.automate, split = "test"}
end
local per_env = o.mode == "specialist" and math.floor(o.envs) or 1

local rows, results = {}, {}
local labels, seen_vals, unseen_vals = {}, {}, {}
for _, name in ipairs(variants) do
  iwm.set_seed(math.floor(o.seed))
  local r = recipe.options(o, set)
  local v = VARIANTS[name]
  r.camera = v.camera or o.camera
  r.curriculum = v.curriculum or o.curriculum
  if v.expert then r.expert_episodes = math.max(1, math.ceil(o.expert_rollouts / per_env)) end
  if v.no_expert then r.expert_episodes, r.pretrain = 0, 0 end
  r.envs_per_assembly = per_env
  r.out = o.out .. "/" .. name
  r.script = "ablations"
  if test then
    r.eval_sets.test = test
    r.eval_order = {"train", "test"}
  end
  print(string.format("\n== variant %s ==", name))
  recipe.print_header(r, o.mode)
  local res = recipe.run(r)
  recipe.report(res, r.out, {script = "ablations", variant = name, mode = o.mode, seed = o.seed,
                             steps = res.summary.steps, camera = r.camera, curriculum = r.curriculum,
                             expert_episodes = r.expert_episodes})
  -- Under mpirun only rank 0 evaluates and reports (recipe.run); the others go on.
  if train.rank() ~= 0 then goto next_run end
  local seen = res.evals.train.success_rate
  local unseen = res.evals.test and res.evals.test.success_rate or nil
  rows[#rows + 1] = {name, seen, unseen or "", res.summary.steps, res.summary.seconds}
  results[name] = {seen = seen, unseen = unseen, steps = res.summary.steps, seconds = res.summary.seconds}
  labels[#labels + 1] = name
  seen_vals[#seen_vals + 1] = seen
  unseen_vals[#unseen_vals + 1] = unseen or 0
  ::next_run::
end

if train.rank() ~= 0 then return end
print(string.format("\n%-20s %10s %10s", "variant", "seen", test and "unseen" or ""))
for _, row in ipairs(rows) do
  print(string.format("%-20s %9.1f%% %10s", row[1], 100 * row[2],
                      row[3] ~= "" and string.format("%9.1f%%", 100 * row[3]) or ""))
end
plot.write_csv(o.out .. "/ablations.csv", {"variant", "success_seen", "success_unseen", "steps", "seconds"}, rows)
iwm.json.write(o.out .. "/ablations.json", {mode = o.mode, seed = o.seed, results = results})
plot.bars{path = o.out .. "/ablations.svg", title = "ablations: success rate (hardest reset, " .. o.mode .. ")",
          ylabel = "success rate", labels = labels, values = seen_vals, ymin = 0, ymax = 1}
print("report: " .. o.out .. "/ablations.json, " .. o.out .. "/ablations.svg")
