-- A specialist: one world model trained online on one assembly (all envs hold it, each with
-- its own randomised scene), with the assembly's curriculum, then evaluated from the hardest
-- reset. Ends with a success-rate report (table on stdout; report.json, success.csv,
-- success.svg, and as the run goes train.csv, eval.csv, episodes.csv and their SVG curves,
-- and a full checkpoint in --out; --export writes the shipped form: weights, config and
-- recipe.json).
--   iwm scripts/specialist.lua                      generated assembly, short default run
--   iwm scripts/specialist.lua --automate ../shared/assets/automate --assembly 00015
--   iwm scripts/specialist.lua --resume out/specialist/checkpoint
--   ... --socket-filter mean          the policy sees the running mean of the noisy socket pose
local cli = require("iwm.cli")
local recipe = require("iwm.recipe")
local train = require("iwm.train")

local argv = {"scripts/specialist.lua", table.unpack(arg or {...})}
local o = cli.parse(arg or {...}, recipe.flags{
  assembly = {"", "assembly id (default: the first id of the set)"},
  envs = {4, "parallel envs"},
  out = {"out/specialist", "output directory"},
  export = {"", "also write the trained policy here (weights, config, recipe.json; no buffers)"},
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
local info = set[1]:info()
local meta = recipe.run_meta(r, res, {script = "specialist", assembly = info.id})
recipe.report(res, o.out, meta)
if o.export ~= "" and train.rank() == 0 then
  local e = res.evals.train
  recipe.export(o.export, res.agent, {
    assembly = info.id, source = info.source, camera = o.camera, noise = o.noise,
    scene_file = o.scene ~= "" and o.scene or nil, socket_filter = res.observation.socket_filter,
    command = meta.command, seed = o.seed,
    env_steps = meta.env_steps, wall_s = meta.wall_s, load_start = meta.load_start,
    load_end = meta.load_end,
    evaluation = e and {episodes = e.episodes, success_rate = e.success_rate} or nil})
  print("exported: " .. o.export)
end
return res
