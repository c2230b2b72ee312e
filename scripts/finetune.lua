-- Finetuning: continue training a (generalist) checkpoint on held-out assemblies, evaluating
-- along the way, so its data-efficiency can be compared with a specialist from scratch
-- (the same script with --from ""). Writes out/<id>/{curve.csv, curve.svg, report.json, ...}
-- and out/curves.svg with every run's curve.
--   iwm scripts/finetune.lua --from out/generalist/checkpoint           every test id
--   iwm scripts/finetune.lua --from out/generalist/checkpoint --ids 00091 --steps 20000
--   iwm scripts/finetune.lua --from "" --ids 00091                      scratch baseline
local cli = require("iwm.cli")
local plot = require("iwm.plot")
local recipe = require("iwm.recipe")
local train = require("iwm.train")

local o = cli.parse(arg or {...}, recipe.flags{
  from = {"", "checkpoint to start from (\"\": train from scratch, the baseline)"},
  ids = {"", "comma-separated assembly ids (default: the test split, the last 10)"},
  envs = {4, "parallel envs per assembly"},
  out = {"out/finetune", "output directory"},
}, "usage: iwm scripts/finetune.lua [flags]")
if o.eval_every <= 0 then o.eval_every = math.max(1, math.floor(o.steps / 4)) end

iwm.set_seed(math.floor(o.seed))
local ids = recipe.list_flag(o.ids)
local set = recipe.assemblies{automate = o.automate, ids = #ids > 0 and ids or nil, split = "test"}
local series, table_rows = {}, {}
for _, asm in ipairs(set) do
  local id = asm:info().id
  local r = recipe.options(o, {asm})
  r.envs_per_assembly = math.floor(o.envs)
  r.script = "finetune"
  r.out = o.out .. "/" .. id
  recipe.print_header(r, o.from ~= "" and "finetune" or "scratch")
  local res = recipe.run(r)
  recipe.report(res, r.out, {script = "finetune", assembly = id, from = o.from, steps = res.summary.steps,
                             seed = o.seed, label = o.from ~= "" and "finetuned" or "scratch"})
  -- Under mpirun only rank 0 evaluates and reports (recipe.run); the others go on.
  if train.rank() ~= 0 then goto next_run end
  local x, y = {}, {}
  for i, c in ipairs(res.summary.curve) do x[i], y[i] = c.step, c.success_rate end
  series[#series + 1] = {name = id, x = x, y = y}
  table_rows[#table_rows + 1] = {id, res.evals.train.success_rate}
  ::next_run::
end
if train.rank() ~= 0 then return end
plot.write_csv(o.out .. "/final.csv", {"assembly", "success_rate"}, table_rows)
plot.lines{path = o.out .. "/curves.svg", title = (o.from ~= "" and "finetuned from " .. o.from or "from scratch"),
           xlabel = "env steps", ylabel = "success rate", ymin = 0, ymax = 1, series = series}
print("curves: " .. o.out .. "/curves.svg")
