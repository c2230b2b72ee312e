-- timeout: 600
-- The shipped recipes end to end at toy size: generalist (seen + zero-shot test split),
-- finetune from its checkpoint with an evaluation curve, evaluate, ablations (blind and the
-- scripted-expert variant), and their bad-input errors. Learning itself is proven by the
-- agent's learning test; this checks the recipes' wiring and files.
local T = require("iwm.test")
local recipe = require("iwm.recipe")
local train = require("iwm.train")

if not (iwm.sim and iwm.agent and iwm.assets) then
  T.case("recipes", function() T.skip("built without sim, agent or assets") end)
  return T.run()
end

local TINY = "{mlp_dim=64, latent_dim=32, enc_dim=32, num_samples=32, num_elites=8, num_pi_trajs=4," ..
             " iterations=2, batch_size=16, seed_steps=64, threads=1}"
local root = T.tmpdir()
local demo_cache = root .. "/demos"

local function script(name, args)
  local chunk = assert(loadfile(iwm.root .. "/scripts/" .. name .. ".lua"))
  local saved = arg
  arg = args
  local ok, res = pcall(chunk, table.unpack(args))
  arg = saved
  if not ok then error(res, 0) end
  return res
end

local function shell(args)
  local cmd = string.format("'%s' %s 2>&1", arg[-1], args)
  local f = io.popen(cmd)
  local out = f:read("a")
  local _, _, code = f:close()
  return code, out
end

T.case("assembly selection and splits", function()
  local set, splits = recipe.assemblies{split = "train", count = 3}
  T.eq(#set, 3)
  T.eq(set[1]:info().id, splits.train[1], "subsets are the first ids in ascending order")
  T.eq(#splits.test, 10, "the test split is the last 10 ids")
  T.eq(splits.test[10], splits.all[#splits.all])
  local test = recipe.assemblies{split = "test", count = 2}
  T.eq(test[1]:info().id, splits.test[1])
  T.fails(function() recipe.assemblies{ids = {"99999"}} end, "no assembly '99999'")
  T.fails(function() recipe.assemblies{split = "val"} end, "unknown split 'val'")
  T.eq(#recipe.list_flag("00001, 00002,00003"), 3)
  T.eq(recipe.table_flag("{mlp_dim=64}", "agent").mlp_dim, 64)
  T.fails(function() recipe.table_flag("{", "agent") end, "%-%-agent: expected a Lua table")
  T.fails(function() recipe.table_flag("42", "agent") end, "got number")
end)

T.case("scripted expert rollouts fill the replay buffer", function()
  local set = recipe.assemblies{split = "train", count = 1}
  local pool, layout = train.pool{assemblies = set, envs_per_assembly = 2, seed = 5, camera = false}
  local agent = recipe.agent{camera = false, seed = 2, steps = 1000,
                             overrides = recipe.table_flag(TINY, "agent")}
  local r = recipe.expert_rollouts{pool = pool, layout = layout, agent = agent, episodes = 2}
  T.eq(r.episodes, 4)
  T.ok(r.successes >= 3, "the oracle inserts the generated assembly (got " .. r.successes .. "/4)")
  local steps = iwm.sim.scene():get().timing.episode_steps
  -- 2 envs x 2 episodes x steps transitions, the last of each episode ending at the final
  -- observation the pool kept before its reset.
  T.eq(agent:info().env_steps, 4 * steps, "every expert step is a stored transition")
  T.eq(agent:info().updates, 0, "expert rollouts do not train")
end)

local gen_out = root .. "/generalist"
T.case("generalist: seen and zero-shot evaluation, demos, checkpoint", function()
  local res = script("generalist", {"--steps", "256", "--count", "2", "--test-count", "1",
                                    "--eval-episodes", "1", "--camera", "none", "--agent", TINY,
                                    "--seed-updates", "5", "--demos", "2", "--demo-cache", demo_cache,
                                    "--expert-episodes", "1", "--pretrain", "5", "--out", gen_out})
  T.eq(res.summary.steps, 256)
  T.eq(res.evals.train.episodes, 2, "one episode per seen assembly")
  T.eq(res.evals.test.episodes, 1, "one episode on the held-out assembly")
  local rep = iwm.json.read(gen_out .. "/report.json")
  T.eq(#rep.meta.train_ids, 2)
  T.eq(rep.meta.test_ids[1], res.evals.test.per_assembly and next(res.evals.test.per_assembly))
  T.ok(rep.train.success_rate >= 0 and rep.test.success_rate >= 0)
  T.ok(iwm.read_file(gen_out .. "/train/success.svg"):find("<svg"))
  T.ok(iwm.read_file(gen_out .. "/test/success.csv"):find("^assembly,episodes"))
  T.ok(iwm.agent.load(gen_out .. "/checkpoint"):info().updates > 0)
  -- The demonstrations were cached: a second request loads them.
  local set = recipe.assemblies{split = "train", count = 1}
  local t0 = iwm.clock()
  local d = recipe.demos(set, {n = 2, seed = 1, cache = demo_cache})
  T.ok(iwm.clock() - t0 < 1.0, "cached demos load quickly")
  T.eq(d[set[1]:info().id]:count(), 2)
end)

-- Issue 18.7: an unwritable --out failed only at the first checkpoint.
T.case("an unwritable --out is a named error at the start", function()
  iwm.write_file(root .. "/a_file", "x")
  local t0 = iwm.clock()
  T.fails(function()
    script("specialist", {"--camera", "none", "--steps", "100000", "--out", root .. "/a_file/run"})
  end, "specialist: %-%-out '.*/a_file/run' is not writable %(")
  T.ok(iwm.clock() - t0 < 30, "refused before training")
  T.fails(function() recipe.check_out(root .. "/a_file/x", "evaluate") end, "evaluate: %-%-out")
  recipe.check_out(root .. "/fresh/out", "x")
  T.eq(io.open(root .. "/fresh/out/.iwm_write_probe", "r"), nil, "the probe is removed")
end)

T.case("a resume with other assemblies than its checkpoint's is a named error", function()
  T.fails(function()
    script("specialist", {"--resume", gen_out .. "/checkpoint", "--camera", "none", "--steps", "512",
                          "--eval-episodes", "1", "--out", root .. "/wrong_resume"})
  end, "the checkpoint trained assemblies {.*}, this run's flags give {00001}")
  T.fails(function() recipe.check_resumed_ids({a = {}, b = {}}, {"a"}, "x") end, "{a,b}.*{a}")
  recipe.check_resumed_ids({b = {}, a = {}}, {"a", "b"}, "x")
  -- The checkpoint records the scene's observation options; another socket filter is caught.
  T.eq(iwm.json.read(gen_out .. "/checkpoint/lua_state.json").observation.socket_filter, "none")
  T.fails(function()
    script("specialist", {"--resume", gen_out .. "/checkpoint", "--camera", "none", "--steps", "512",
                          "--socket-filter", "mean", "--eval-episodes", "1",
                          "--out", root .. "/wrong_resume"})
  end, "trained with observation.socket_filter = 'none', this run's scene gives 'mean'; pass the "
       .. "same %-%-socket%-filter none")
  local meta = {reward = "", scene = ""}
  local now = {meta = meta, observation = {rotation = "relative", socket_filter = "mean"}}
  T.fails(function() recipe.check_resumed({meta = meta}, now, "old") end,
          "socket_filter = 'none'")  -- checkpoints from before the filter: always none
  recipe.check_resumed({}, {meta = meta, observation = {rotation = "relative",
                                                        socket_filter = "none"}}, "old")
  recipe.check_resumed({meta = meta, observation = now.observation}, now, "x")
  T.fails(function() recipe.check_resumed({observation = {rotation = "world", socket_filter = "mean"}},
                                          now, "x") end,
          "observation.rotation = 'world', this run's scene gives 'relative'; pass the same %-%-scene")
  T.fails(function() recipe.check_resumed({meta = {scene = "a.lua"}}, now, "x") end,
          "trained with %-%-scene 'a.lua', this run gives ''; pass the same %-%-scene")
  T.fails(function() recipe.options({socket_filter = "median", expert = "observed",
                                     expert_buffer = "prior", steps = 1, seed = 1, demos = 0,
                                     expert_episodes = 0}, {}) end,
          "%-%-socket%-filter: expected none, mean or table %(got 'median'%)")
end)

T.case("finetune from the generalist, with an evaluation curve", function()
  local out = root .. "/finetune"
  local before = iwm.agent.load(gen_out .. "/checkpoint"):info().updates
  script("finetune", {"--from", gen_out .. "/checkpoint", "--camera", "none", "--ids", "00091",
                      "--steps", "256", "--envs", "2", "--eval-episodes", "1", "--demos", "0",
                      "--expert-episodes", "1", "--pretrain", "5", "--out", out})
  local csv = iwm.read_file(out .. "/00091/eval.csv")
  local rows = 0
  for _ in csv:gmatch("\n%d") do rows = rows + 1 end
  T.eq(rows, 5, "evaluated at the start and every steps/4 env steps")
  T.ok(iwm.agent.load(out .. "/00091/checkpoint"):info().updates > before, "finetuning trained")
  T.ok(iwm.read_file(out .. "/curves.svg"):find("<polyline"))
  local code, msg = shell(string.format("'%s/scripts/finetune.lua' --from '%s/checkpoint' --ids 00091 --steps 8 --out '%s/x'",
                                        iwm.root, gen_out, root))
  T.ok(code ~= 0 and msg:find("has no depth"), "a blind checkpoint with a camera is refused: " .. msg)
end)

T.case("evaluate a checkpoint on a split", function()
  local out = root .. "/evaluate"
  local eval = script("evaluate", {"--checkpoint", gen_out .. "/checkpoint", "--camera", "none",
                                   "--split", "test", "--count", "2", "--episodes", "1", "--out", out})
  T.eq(eval.episodes, 2)
  T.eq(iwm.json.read(out .. "/report.json").evaluation.episodes, 2)
  local code, msg = shell(string.format("'%s/scripts/evaluate.lua'", iwm.root))
  T.eq(code, 2)
  T.ok(msg:find("%-%-checkpoint is required"), msg)
end)

T.case("specialist --export, evaluate the exported policy, curves over runs", function()
  local out, exp = root .. "/spec", root .. "/exported"
  script("specialist", {"--steps", "256", "--envs", "2", "--camera", "none", "--agent", TINY,
                        "--eval-episodes", "2", "--eval-every", "128", "--curve-episodes", "2",
                        "--demos", "0", "--expert-episodes", "1", "--pretrain", "5",
                        "--socket-filter", "mean", "--out", out, "--export", exp})
  local meta = iwm.json.read(exp .. "/recipe.json")
  T.eq(meta.camera, "none")
  T.eq(meta.socket_filter, "mean", "the exported policy names the socket filter it saw")
  T.eq(iwm.json.read(out .. "/report.json").meta.socket_filter, "mean")
  -- Resumed without the flag, the run would see the raw socket pose: a named error; with it,
  -- the resume goes on (to the same step count: only the final evaluation runs).
  T.fails(function()
    script("specialist", {"--resume", out .. "/checkpoint", "--camera", "none", "--steps", "256",
                          "--agent", TINY, "--eval-episodes", "1", "--out", root .. "/spec_resume"})
  end, "observation.socket_filter = 'mean', this run's scene gives 'none'")
  local resumed = script("specialist", {"--resume", out .. "/checkpoint", "--camera", "none",
                                        "--steps", "256", "--agent", TINY, "--eval-episodes", "1",
                                        "--demos", "0", "--socket-filter", "mean",
                                        "--out", root .. "/spec_resume"})
  T.eq(resumed.observation.socket_filter, "mean")
  T.eq(meta.env_steps, 256)
  T.ok(meta.command:find("specialist.lua") and meta.evaluation.episodes == 2, "how it was trained")
  T.ok(io.open(exp .. "/train_state.safetensors") == nil, "weights and config only")
  -- evaluate.lua takes the camera from recipe.json: no --camera needed for a blind policy.
  local eval = script("evaluate", {"--checkpoint", exp, "--ids", "00001", "--episodes", "2",
                                   "--envs-per-assembly", "2", "--out", root .. "/evexp",
                                   "--video", root .. "/evexp.avi"})
  T.eq(eval.episodes, 2)
  local avi = iwm.read_file(root .. "/evexp.avi")
  T.ok(#avi > 10000 and avi:sub(1, 4) == "RIFF", "--video writes the episode (iwm.video)")
  T.eq(iwm.json.read(root .. "/evexp/report.json").meta.video.path, root .. "/evexp.avi")
  T.eq(iwm.json.read(root .. "/evexp/report.json").meta.socket_filter, "mean",
       "evaluate.lua takes the socket filter from recipe.json")
  local rows = require("iwm.plot").read_csv(out .. "/eval.csv").rows
  T.eq(#rows, 3, "curve points at 0, 128 and 256 env steps")
  script("curves", {"--groups", "a=" .. out .. ";b=" .. out .. "," .. out, "--out", root .. "/curves"})
  local c = require("iwm.plot").read_csv(root .. "/curves.csv").rows
  T.eq(#c, 6, "3 points per group")
  T.eq(tonumber(c[4].runs), 2)
  T.ok(iwm.read_file(root .. "/curves_wall.svg"):find("<polygon"), "the 95% band is drawn")
  T.ok(iwm.read_file(root .. "/curves_thresholds.csv"):find("^group,steps_to_0.5"))
end)

T.case("ablations: variants side by side", function()
  local out = root .. "/ablations"
  script("ablations", {"--steps", "128", "--envs", "2", "--eval-episodes", "1", "--agent", TINY,
                       "--seed-updates", "5", "--variants", "blind,expert", "--expert-rollouts", "2", "--demos", "0",
                       "--pretrain", "5", "--out", out})
  local rep = iwm.json.read(out .. "/ablations.json")
  T.ok(rep.results.blind and rep.results.expert, "both variants reported")
  T.ok(iwm.read_file(out .. "/ablations.csv"):find("\nexpert,"))
  T.ok(iwm.read_file(out .. "/ablations.svg"):find("<svg"))
  local code, msg = shell(string.format("'%s/scripts/ablations.lua' --variants default,colour", iwm.root))
  T.eq(code, 2)
  T.ok(msg:find("unknown variant 'colour'"), msg)
end)

T.case("--reward and --scene change the episode as documented", function()
  local scene = root .. "/short_scene.lua"
  iwm.write_file(scene, "return {timing = {episode_steps = 16}}\n")
  local function run(name, extra)
    local out = root .. "/" .. name
    local args = {"--steps", "64", "--envs", "2", "--camera", "none", "--agent", TINY,
                  "--eval-episodes", "1", "--demos", "0", "--expert-episodes", "0",
                  "--scene", scene, "--out", out}
    for _, a in ipairs(extra) do args[#args + 1] = a end
    script("specialist", args)
    local rows = {}
    local lines = {}
    for line in iwm.read_file(out .. "/episodes.csv"):gmatch("[^\n]+") do lines[#lines + 1] = line end
    local function fields(line)
      local f = {}
      for v in (line .. ","):gmatch("([^,]*),") do f[#f + 1] = v end
      return f
    end
    local head = {}
    for k, c in ipairs(fields(lines[1])) do head[c] = k end
    for i = 2, #lines do
      local f = fields(lines[i])
      rows[#rows + 1] = {length = tonumber(f[head.length]), ret = tonumber(f[head["return"]])}
    end
    return rows, out
  end
  -- The scene file's 16-step episodes: 64 env steps on 2 envs are 2 episodes each; a reward
  -- of 2 per step makes every return twice its length.
  local rows = run("reward_fn", {"--reward", "function(terms, i, prev) return 2 end"})
  T.eq(#rows, 4, "4 episodes of 16 steps")
  for _, r in ipairs(rows) do
    T.eq(r.length, 16, "the scene file's episode length")
    T.near(r.ret, 32, 1e-9, "2 per step")
  end
  -- Weights: the success bonus alone counts the successful steps, as a function of the
  -- success term does (same seed, random actions: the same episodes).
  local counted, out = run("reward_weights", {"--reward", "{distance=0, imitation=0, success=1}"})
  local by_fn = run("reward_success", {"--reward", "function(terms, i) return terms.success[i] and 1 or 0 end"})
  T.eq(#counted, #by_fn)
  for k, r in ipairs(counted) do
    T.eq(r.ret, by_fn[k].ret, "episode " .. k .. ": the weights and the function agree")
    T.ok(r.ret >= 0 and r.ret <= r.length and math.floor(r.ret) == r.ret, "a count of steps")
  end
  local total = 0
  for _, r in ipairs(counted) do total = total + r.ret end
  T.ok(total > 0, "the easiest curriculum start succeeds at some steps")
  -- The default reward is not constant: -log(distance) > 0 for a plug centimetres away.
  local paper = run("reward_default", {})
  T.ok(paper[1].ret > 16, "the paper's reward: " .. paper[1].ret)
  -- A resume must use the checkpoint's reward and scene.
  T.fails(function()
    script("specialist", {"--steps", "96", "--envs", "2", "--camera", "none", "--agent", TINY,
                          "--eval-episodes", "1", "--demos", "0", "--scene", scene,
                          "--resume", out .. "/checkpoint", "--out", out})
  end, "trained with %-%-reward '{distance=0, imitation=0, success=1}', this run gives ''")
  T.fails(function()
    script("specialist", {"--steps", "96", "--envs", "2", "--camera", "none", "--agent", TINY,
                          "--eval-episodes", "1", "--demos", "0",
                          "--reward", "{distance=0, imitation=0, success=1}",
                          "--resume", out .. "/checkpoint", "--out", out})
  end, "trained with %-%-scene")
  -- Bad rewards are named errors before anything runs, or at the first step.
  T.fails(function() recipe.reward("{distnce=1}") end, "%-%-reward: .*distnce")
  T.fails(function() recipe.reward("{") end, "%-%-reward: ")
  T.fails(function() recipe.reward("42") end, "cannot load the reward file '42'")
  T.fails(function() recipe.reward("return 1") end, "%-%-reward: ")
  local bad = recipe.reward("function(terms, i) return 'x' end")
  T.fails(function() bad({}, 1, 0) end, "returned x for env 1 %(expected a finite number%)")
  T.fails(function() recipe.reward("function(terms, i) return 0/0 end")({}, 3, 0) end, "for env 3")
end)

T.run()
