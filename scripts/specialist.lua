-- A specialist: one world model trained online on one assembly (all envs hold it, each with
-- its own randomised scene), with the assembly's curriculum, then evaluated from the hardest
-- reset. Ends with a success-rate report (table on stdout; report.json, success.csv,
-- success.svg, training.svg, episodes.csv and a full checkpoint in --out).
--   iwm scripts/specialist.lua                      generated assembly, short default run
--   iwm scripts/specialist.lua --automate ../shared/assets/automate --assembly 00015
--   iwm scripts/specialist.lua --resume out/specialist/checkpoint
local cli = require("iwm.cli")
local recipe = require("iwm.recipe")

local argv = {"scripts/specialist.lua", table.unpack(arg or {...})}
local o = cli.parse(arg or {...}, recipe.flags{
  assembly = {"", "assembly id (default: the first id of the set)"},
  envs = {4, "parallel envs"},
  out = {"out/specialist", "output directory"},
}, "usage: iwm scripts/specialist.lua [flags]")

iwm.set_seed(math.floor(o.seed))
local set = recipe.assemblies{automate = o.automate, ids = o.assembly ~= "" and {o.assembly} or nil,
                              split = "all", count = 1}
local r = recipe.options(o, set)
r.envs_per_assembly = math.floor(o.envs)
r.script = "specialist"
r.argv = argv
r.label = "specialist " .. set[1]:info().id
recipe.print_header(r, "specialist")
local res = recipe.run(r)
recipe.report(res, o.out, recipe.run_meta(r, res, {script = "specialist", assembly = set[1]:info().id}))
return res
