-- Evaluation protocol: a checkpoint's success rate from the hardest reset (the full
-- initial-state distribution), acting in eval mode, per assembly of a split.
--   iwm scripts/evaluate.lua --checkpoint models/specialist-00001 --ids 00001 --episodes 20
--   iwm scripts/evaluate.lua --checkpoint out/generalist/checkpoint --split test --episodes 100
--   iwm scripts/evaluate.lua --checkpoint out/specialist/checkpoint --ids 00001 --video ep.avi
-- The camera mount and image size come from the checkpoint (its recipe.json, or its config:
-- a depth agent uses the default mount) unless --camera is given. A shipped policy (weights
-- and config only) and a full training checkpoint both load.
-- Writes out/{report.json, success.csv, success.svg, episodes.csv} (and the video if asked).
-- Under mpirun the episodes are split over the ranks (lua/iwm/evaluation.lua: each episode
-- seeded by its assembly and episode index, so episodes.csv is the same for any number of
-- ranks); rank 0 gathers them and alone prints and writes:
--   mpirun -np 4 build/iwm scripts/evaluate.lua --checkpoint models/specialist-00001 --ids 00001
local cli = require("iwm.cli")
local evaluation = require("iwm.evaluation")
local recipe = require("iwm.recipe")
local train = require("iwm.train")
local video_lib = require("iwm.video")

local o = cli.parse(arg or {...}, {
  checkpoint = {"", "agent checkpoint or shipped policy directory (required)"},
  automate = {"", "AutoMate directory (default: our generated set)"},
  split = {"test", "train, test (the last 10 ids) or all"},
  ids = {"", "comma-separated ids (instead of --split)"},
  count = {0, "only the first N ids of the split"},
  episodes = {100, "episodes per assembly (the paper: 100)"},
  envs_per_assembly = {10, "parallel envs per assembly (one planner call for all)"},
  camera = {"", "camera mount: default, alt or none (default: what the checkpoint was trained with)"},
  noise = {false, "depth sensor noise"},
  scene = {"", "scene file (default: the checkpoint's, else AutoMate's values)"},
  socket_filter = {"", "socket pose filter: none, mean or table (default: the checkpoint's, else the scene's)"},
  agent = {"", "planner overrides for the loaded agent, e.g. {planner=\"cem\", eval_mpc=true, num_samples=128}"},
  video = {"", "also write a video of one episode (wrist depth beside the external view) here"},
  seed = {1, "seed of the evaluation scenes"},
  out = {"out/evaluate", "output directory"},
}, "usage: iwm scripts/evaluate.lua --checkpoint DIR [flags]")
if o.checkpoint == "" then
  io.stderr:write("evaluate.lua: --checkpoint is required\n")
  os.exit(2)
end
iwm.set_seed(math.floor(o.seed))
recipe.check_out(o.out, "evaluate.lua")
local agent = iwm.agent.load(o.checkpoint)
local meta = recipe.checkpoint_meta(o.checkpoint, agent)
local camera = o.camera ~= "" and o.camera or meta.camera or "default"
recipe.check_camera(agent, o.checkpoint, camera, "evaluate.lua")
local overrides = recipe.table_flag(o.agent, "agent")
if next(overrides) then agent:configure(overrides) end
local scene_file = o.scene ~= "" and o.scene or meta.scene_file
local scene = recipe.scene(scene_file, o.socket_filter ~= "" and o.socket_filter or meta.socket_filter)
local noise = o.noise or meta.noise == true
local ids = recipe.list_flag(o.ids)
local set = recipe.assemblies{automate = o.automate, ids = #ids > 0 and ids or nil, split = o.split,
                              count = math.floor(o.count)}
local image_size = agent:info().config.image_size
local rank, ranks = iwm.dist and iwm.dist.rank() or 0, iwm.dist and iwm.dist.size() or 1
if rank == 0 then
  print(string.format("evaluate: %s (%d updates, camera %s, %dx%d depth) on %d assemblies, %d episodes each%s",
                      o.checkpoint, agent:info().updates, camera, image_size, image_size, #set, o.episodes,
                      ranks > 1 and string.format(" (%d ranks)", ranks) or ""))
end
local t0 = iwm.clock()
local eval = evaluation.run{agent = agent, assemblies = set, episodes = math.floor(o.episodes),
                            envs_per_assembly = math.floor(o.envs_per_assembly), seed = math.floor(o.seed),
                            camera = camera ~= "none" and camera or false, image_size = image_size,
                            noise = noise, scene = scene}
local seconds = iwm.clock() - t0
if rank ~= 0 then return eval end
local video
if o.video ~= "" then
  video = video_lib.record_episode{
    agent = agent, assembly = set[1], path = o.video, camera = camera, image_size = image_size,
    seed = math.floor(o.seed) + 1, scene = scene, noise = noise}
  print(string.format("video: %s (%d frames, %s)", o.video, video.frames,
                      video.success and "inserted" or "not inserted"))
end
local summary = {per_assembly = eval.per_assembly, success_rate = eval.success_rate,
                 episodes = eval.episodes}
train.report(nil, summary, o.out, {script = "evaluate", checkpoint = o.checkpoint, split = o.split,
                                   episodes = o.episodes, seed = o.seed, seconds = seconds,
                                   ranks = ranks, camera = camera, load = recipe.load_average(),
                                   socket_filter = scene:get().observation.socket_filter,
                                   video = video and {path = o.video, success = video.success} or nil})
evaluation.write_episodes(o.out .. "/episodes.csv", eval.rows)
print("episodes: " .. o.out .. "/episodes.csv")
return eval
