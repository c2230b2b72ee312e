-- The pieces the shipped recipes (scripts/specialist, generalist, finetune, evaluate,
-- ablations) share: choosing assemblies and splits, making an agent, demonstrations for the
-- imitation term, scripted expert rollouts, and the specialist / generalist runs themselves
-- as functions (the ablations script calls them once per variant).
--   local recipe = require("iwm.recipe")
--   recipe.table_flag(s, name)     a Lua table literal from a command-line flag ("{mlp_dim=64}")
--   recipe.list_flag(s)            "a,b,c" -> {"a", "b", "c"} ("" -> {})
--   recipe.assemblies{automate=, ids=, split=, count=}
--                                  iwm.assets Assemblies: from an AutoMate directory or our
--                                  generated default set; ids: a list (wins over split);
--                                  split: "train" (all but the last 10 ids), "test" (the last
--                                  10) or "all"; count: the first `count` of them (ascending
--                                  ids, as the paper selects subsets). Returns the list and
--                                  {train=, test=, all=} id lists of the whole set
--   recipe.agent{preset=, camera=, seed=, steps=, overrides=}
--                                  a new agent: TD-MPC2's discount heuristic from the scene's
--                                  episode length, buffer sized to the run, depth iff camera
--   recipe.load_agent(dir, camera, who)   a checkpoint whose depth input matches the camera
--                                  flag (named error otherwise; recipe.check_camera(agent, ...))
--   recipe.demos(assemblies, {n=, seed=, cache=})
--                                  id -> Demos (AutoMate disassembly paths, reversed), made
--                                  once and cached as safetensors under `cache`
--   recipe.expert_rollouts{pool=, layout=, agent=, episodes=, reward=, expert=}
--                                  feeds `episodes` scripted-expert episodes per env into the
--                                  agent's replay buffer (the paper's "expert demonstrations"
--                                  ablation; our expert is iwm.oracle, which sees the true
--                                  socket pose, where the paper used trained specialists)
--   recipe.flags(extra)            the command-line flags every training recipe takes, plus extra
--   recipe.options(o, assemblies)  recipe.run's options from parsed flags
--   recipe.check_out(dir, who)     a named error unless dir can be created and written
--   recipe.run(o)                  one training run and its evaluations (see the comment there);
--                                  under mpirun a data-parallel run (docs/distributed.md)
--   recipe.report(result, out, meta)   success tables on stdout, report.json, CSV and SVG files
--                                  (rank 0 only)
local curriculum = require("iwm.curriculum")
local oracle = require("iwm.oracle")
local reward_lib = require("iwm.reward")
local runlog = require("iwm.runlog")
local train = require("iwm.train")

local recipe = {}

function recipe.table_flag(s, name)
  if s == nil or s == "" then return {} end
  local chunk, err = load("return " .. s, "=--" .. name, "t", {})
  if not chunk then
    error(string.format("--%s: expected a Lua table such as {mlp_dim=64} (%s)", name, err), 0)
  end
  local ok, v = pcall(chunk)
  if not ok or type(v) ~= "table" then
    error(string.format("--%s: expected a Lua table such as {mlp_dim=64} (got %s)", name,
                        ok and type(v) or tostring(v)), 0)
  end
  return v
end

function recipe.list_flag(s)
  local out = {}
  for item in tostring(s or ""):gmatch("[^,%s]+") do out[#out + 1] = item end
  return out
end

function recipe.assemblies(o)
  iwm.check_options(o, {automate = "string?", ids = "table?", split = "string?", count = "integer?"},
                    "recipe.assemblies")
  local all
  if o.automate and o.automate ~= "" then
    all = iwm.assets.automate_ids(o.automate)
  else
    local set = iwm.assets.default_set()   -- generated on first use
    all = {}
    for i, a in ipairs(set) do all[i] = a:info().id end
  end
  if #all == 0 then error("recipe.assemblies: the assembly set is empty", 2) end
  table.sort(all)
  local tr, te = iwm.assets.split(all)
  local splits = {train = tr, test = te, all = all}
  local want
  if o.ids and #o.ids > 0 then
    want = o.ids
  else
    local split = o.split or "train"
    want = splits[split]
    if not want then
      error(string.format("recipe.assemblies: unknown split '%s' (expected train, test or all)", split), 2)
    end
  end
  if o.count and o.count > 0 and o.count < #want then
    local cut = {}
    for i = 1, o.count do cut[i] = want[i] end
    want = cut
  end
  local known = {}
  for _, id in ipairs(all) do known[id] = true end
  for _, id in ipairs(want) do
    if not known[id] then
      error(string.format("recipe.assemblies: no assembly '%s' in the set (ids %s .. %s)", id, all[1],
                          all[#all]), 2)
    end
  end
  local list
  if o.automate and o.automate ~= "" then
    list = iwm.assets.load_automate(o.automate, want)
  else
    list = iwm.assets.default_set(want)
  end
  return list, splits
end

-- The scene of a run: a scene file (--scene), else AutoMate's defaults; socket_filter (the
-- --socket-filter flag; nil or "": the scene's) overrides its observation.socket_filter.
function recipe.scene(file, socket_filter)
  local over = nil
  if socket_filter and socket_filter ~= "" then over = {observation = {socket_filter = socket_filter}} end
  if file and file ~= "" then return iwm.sim.scene(file, over) end
  return iwm.sim.scene(over)
end

-- The reward of a run (--reward): reward.from_spec (lua/iwm/reward.lua).
function recipe.reward(spec) return reward_lib.from_spec(spec) end

-- What a resumed run must share with its checkpoint besides the assemblies and the camera:
-- the flags that change what the agent learnt from (lua_state.json's meta, "" when not given)
-- and the scene's observation options (its observation: a policy trained on the filtered
-- socket pose meets another input on the raw one). `before`: the value of checkpoints written
-- before the entry was recorded (nil: such checkpoints are not checked); `pass`: what to pass.
local RESUME_FLAGS = {"reward", "scene"}
local RESUME_CHECKS = {
  {part = "meta", key = "reward", pass = "--reward"},
  {part = "meta", key = "scene", pass = "--scene"},
  {part = "observation", key = "socket_filter", before = "none",
   pass = "--socket-filter %s (or --scene)"},
  {part = "observation", key = "rotation", pass = "--scene"},
}

-- saved, now: {meta = {reward =, scene =}, observation = scene:get().observation}; the saved
-- parts are nil for checkpoints written before they were recorded.
function recipe.check_resumed(saved, now, path)
  for _, c in ipairs(RESUME_CHECKS) do
    local was = (saved[c.part] or {})[c.key]
    if was == nil then was = c.before end
    local is = now[c.part][c.key]
    if c.part == "meta" then is = is or "" end
    if was ~= nil and was ~= is then
      local what = c.part == "meta" and string.format("--%s '%s'", c.key, tostring(was))
                   or string.format("observation.%s = '%s'", c.key, tostring(was))
      local gives = c.part == "meta" and "this run gives" or "this run's scene gives"
      error(string.format("--resume %s: the checkpoint was trained with %s, %s '%s'; pass the same %s",
                          path, what, gives, tostring(is), string.format(c.pass, tostring(was))), 0)
    end
  end
end

function recipe.agent(o)
  iwm.check_options(o, {preset = "string?", camera = "any?", seed = "integer?", steps = "integer?",
                        overrides = "table?", scene = "userdata?"}, "recipe.agent")
  local f = (o.scene or iwm.sim.scene()):get().timing.episode_steps / 5
  -- The observation and action sizes are the env's.
  local cfg = {preset = o.preset or "cpu", use_depth = o.camera ~= false and o.camera ~= "none",
               prop_dim = iwm.sim.obs_dim, action_dim = iwm.sim.action_dim,
               seed = o.seed or 1, discount = math.max(0.95, math.min(0.995, (f - 1) / f)),
               buffer_capacity = (o.steps or 100000) + 4096}
  for k, v in pairs(o.overrides or {}) do cfg[k] = v end
  return iwm.agent.new(cfg)
end

-- The agent's depth input must match the camera flag ("none" = blind).
function recipe.check_camera(agent, dir, camera, who)
  local uses = agent:info().config.use_depth
  if uses ~= (camera ~= "none" and camera ~= false) then
    error(string.format("%s: the checkpoint %s %s depth, but --camera is %s", who or "recipe", dir,
                        uses and "uses" or "has no", tostring(camera)), 0)
  end
  return agent
end

function recipe.load_agent(dir, camera, who)
  return recipe.check_camera(iwm.agent.load(dir), dir, camera, who)
end

function recipe.demos(assemblies, o)
  o = o or {}
  iwm.check_options(o, {n = "integer?", seed = "integer?", cache = "string?", progress = "boolean?"},
                    "recipe.demos")
  local n = o.n or 100
  local out = {}
  if n <= 0 then return out end
  local cache = o.cache
  if cache then os.execute("mkdir -p '" .. cache .. "'") end
  for _, a in ipairs(assemblies) do
    local info = a:info()
    -- Keyed by the set's folder too: our generated set's folder names its generator version,
    -- so demonstrations of an older geometry are never reused.
    local set_tag = (info.source or "set") .. "-" .. ((info.dir or ""):match("([^/]+)/*$") or "")
    local path = cache and string.format("%s/%s-%s-n%d-s%d.safetensors", cache, set_tag, info.id, n,
                                         o.seed or 1)
    local demos
    if path then
      local ok, d = pcall(iwm.sim.load_demos, path)
      if ok then demos = d end
    end
    if not demos then
      demos = iwm.sim.generate_demos(iwm.sim.assembly(a), n, {seed = o.seed or 1,
                                                              progress = o.progress ~= false})
      if path then demos:save(path) end
    end
    if demos:count() > 0 then
      out[info.id] = demos
    else
      iwm.log.warn(string.format("recipe.demos: no disassembly path of %s succeeded in %d attempts; "
                                    .. "its imitation term stays 0", info.id, demos:attempts()))
    end
  end
  return out
end

-- The scripted experts: name -> function(pool) returning a policy(obs) -> actions.
--   oracle: iwm.oracle, which sees the true poses; observed: the same strategy computed from
--   the agent's own noisy observation (so a policy can clone it exactly)
recipe.experts = {
  oracle = function(pool) return function() return oracle.actions(pool) end end,
  observed = function(pool) return function() return oracle.observed_actions(pool) end end,
}

function recipe.expert_rollouts(o)
  iwm.check_options(o, {pool = "userdata", layout = "table", agent = "userdata", episodes = "integer",
                        reward = "function?", expert = "function?", prior = "boolean?",
                        scene = "userdata?"},
                    "recipe.expert_rollouts")
  local pool = o.pool
  local expert = o.expert or function() return oracle.actions(pool) end
  -- The expert starts from the full (hardest) initial-state distribution.
  local hardest = {}
  for _, id in ipairs(o.layout.ids) do
    hardest[id] = curriculum.new{kind = "none", disassembly_m = o.layout.disassembly[id]}
  end
  local steps = o.episodes * (o.scene or iwm.sim.scene()):get().timing.episode_steps * pool:size()
  local summary = train.run{pool = pool, layout = o.layout, agent = o.agent, steps = steps,
                            reward = o.reward, curriculum = hardest, policy = expert, learn = false,
                            label = "expert", prior = o.prior}
  local successes = 0
  for _, row in ipairs(summary.rows) do successes = successes + row[5] end
  return {episodes = summary.episodes, successes = successes}
end

-- A resumed run must train the assemblies its checkpoint trained (its curricula are per id):
-- the flags that choose them (--automate, --assembly, --ids, --generated) are not stored.
function recipe.check_resumed_ids(curricula, ids, path)
  local have, want = {}, {}
  for id in pairs(curricula) do have[#have + 1] = id end
  for _, id in ipairs(ids) do want[#want + 1] = id end
  table.sort(have); table.sort(want)
  local a, b = table.concat(have, ","), table.concat(want, ",")
  if a ~= b then
    local function short(s) return #s > 60 and s:sub(1, 57) .. "..." or s end
    error(string.format("--resume %s: the checkpoint trained assemblies {%s}, this run's flags "
                        .. "give {%s}; pass the flags that chose them (--automate, --assembly, "
                        .. "--ids) again", path, short(a), short(b)), 0)
  end
end

-- One curriculum per assembly id.
local function make_curricula(ids, layout, kind)
  local cur = {}
  for _, id in ipairs(ids) do
    cur[id] = curriculum.new{kind = kind, disassembly_m = layout.disassembly[id]}
  end
  return cur
end

-- The machine's load averages (1, 5, 15 min) from /proc/loadavg, or nil elsewhere.
function recipe.load_average()
  local f = io.open("/proc/loadavg", "r")
  if not f then return nil end
  local a, b, c = f:read("l"):match("^(%S+) (%S+) (%S+)")
  f:close()
  return {tonumber(a), tonumber(b), tonumber(c)}
end

-- A training run (specialist or generalist) and its evaluation, shared by both recipes.
--   o: assemblies (iwm.assets list), eval_sets ({name = assemblies list}, evaluated after
--   training; the training set is "train"), envs_per_assembly, steps, preset, camera ("default",
--   "alt" or "none"), noise (depth sensor noise), curriculum kind, demos (n per assembly, 0 =
--   none; cache dir), expert_episodes (per env) and expert_buffer ("prior": the agent's
--   prior-data buffer, sampled RLPD-style; "online": the replay buffer), pretrain (gradient
--   updates on the prior data before online training), eval_episodes, eval_envs (parallel
--   envs of an evaluation), eval_every / curve_episodes (the learning curve), log_every, utd,
--   seed_updates, seed, out, resume, overrides (agent table), checkpoint_every, from (a
--   checkpoint to start from: finetuning)
--   -> {summary=, evals = {name -> eval}, agent=}
-- Under mpirun with N > 1 ranks the run is data-parallel: every rank builds the same agent
-- (rank 0's weights are broadcast), runs its own pool (a specialist's envs seeded per rank, a
-- generalist's assemblies divided among the ranks, which must divide their count), its own
-- replay buffer, curricula and planning (acting stream seeded per rank), and each update
-- averages the ranks' gradients (iwm.dist.data_parallel, weight hashes compared every 100
-- updates). Rank 0 alone logs (the job's counters: env steps of all ranks, every rank's
-- episodes), evaluates and reports; every rank checkpoints (rank r > 0 into
-- <dir>.rank<r>, see train.checkpoint) and resumes from its own. With one rank nothing of this
-- applies and a run is the same, bit for bit, as without MPI.
function recipe.run(o)
  local t0 = iwm.clock()
  if o.out then recipe.check_out(o.out, o.script) end
  local rank, ranks = train.rank()
  local camera = o.camera ~= "none" and o.camera or false
  local scene = recipe.scene(o.scene, o.socket_filter)
  local observation = scene:get().observation
  local reward = recipe.reward(o.reward)
  local meta = {}
  for _, k in ipairs(RESUME_FLAGS) do meta[k] = o[k] or "" end
  local agent, start_step, curricula, wall0, loop
  if o.resume and o.resume ~= "" then
    local saved, saved_observation
    agent, start_step, curricula, wall0, saved, saved_observation, loop = train.resume(o.resume)
    recipe.check_resumed({meta = saved, observation = saved_observation},
                         {meta = meta, observation = observation}, o.resume)
    recipe.check_camera(agent, o.resume, o.camera, o.script)
    print(string.format("resumed from %s at step %d (%.1f min of wall-clock so far)", o.resume,
                        start_step, wall0 / 60))
  elseif o.from and o.from ~= "" then
    agent = recipe.load_agent(o.from, o.camera, o.script)
    print(string.format("starting from %s (%d updates)", o.from, agent:info().updates))
  else
    agent = recipe.agent{preset = o.preset, camera = camera, seed = o.seed, steps = o.steps,
                         overrides = o.overrides, scene = scene}
    -- Each rank explores on its own stream (a resumed one continues its saved stream).
    if ranks > 1 then agent:set_act_seed(o.seed, 1 + rank) end
  end
  if ranks > 1 then
    iwm.dist.data_parallel(agent, {check_every = 100, precision = o.grad_precision or "float32"})
  end
  local image_size = agent:info().config.image_size
  -- The logs count the job's env steps (every rank's: train.run).
  local log = o.out and rank == 0 and runlog.new{dir = o.out, resume_step = start_step and start_step * ranks,
                                                  label = o.label or o.script} or nil
  local assemblies = o.assemblies
  if ranks > 1 and #assemblies > 1 then
    if #assemblies % ranks ~= 0 then
      error(string.format("recipe.run: %d assemblies cannot be divided among %d ranks (every rank " ..
                          "needs a pool of the same size)", #assemblies, ranks), 2)
    end
    assemblies = {}
    for k, a in ipairs(o.assemblies) do
      if (k - 1) % ranks == rank then assemblies[#assemblies + 1] = a end
    end
  end
  local demos = recipe.demos(o.assemblies, {n = o.demos or 0, seed = o.seed, cache = o.demo_cache})
  local pool, layout = train.pool{assemblies = assemblies, envs_per_assembly = o.envs_per_assembly,
                                  seed = o.seed + (ranks > 1 and 7919 * rank or 0), camera = camera,
                                  image_size = image_size,
                                  noise = o.noise, demos = demos, scene = scene}
  if curricula then recipe.check_resumed_ids(curricula, layout.ids, o.resume) end
  curricula = curricula or make_curricula(layout.ids, layout, o.curriculum or "adaptive")
  if (o.expert_episodes or 0) > 0 and not (o.resume and o.resume ~= "") then
    local kind = o.expert or "oracle"
    local r = recipe.expert_rollouts{pool = pool, layout = layout, agent = agent,
                                     episodes = o.expert_episodes,
                                     prior = (o.expert_buffer or "prior") == "prior",
                                     expert = recipe.experts[kind](pool), scene = scene,
                                     reward = reward}
    print(string.format("expert rollouts (%s): %d episodes, %d successful, into the %s buffer", kind,
                        r.episodes, r.successes, o.expert_buffer or "prior"))
    if (o.pretrain or 0) > 0 then
      local tp = iwm.clock()
      local st = agent:update(o.pretrain)
      print(string.format("pretrained on them: %d updates in %.0f s (consistency %.3g, value %.3g%s)",
                          o.pretrain, iwm.clock() - tp, st.consistency_loss, st.value_loss,
                          st.bc_loss and string.format(", bc %.3g", st.bc_loss) or ""))
      -- A pretrained agent acts from its first step: no random seed phase (MoDem seeds
      -- with the demonstrations instead), and its seed updates are the pretraining.
      agent:configure{seed_steps = 0}
      o.seed_updates = 0
    end
  end
  -- Evaluations run their episodes on parallel envs (one planner call for all of them).
  local per_eval = math.max(1, math.floor((o.eval_envs or 10) / #o.assemblies))
  local function eval_pool(list, seed)
    return train.pool{assemblies = list, envs_per_assembly = per_eval, seed = seed, camera = camera,
                      image_size = image_size, noise = o.noise, scene = scene,
                      demos = list == o.assemblies and demos or nil}
  end
  local eval_fn
  local curve = {}
  if (o.eval_every or 0) > 0 and rank == 0 then
    local epool, elayout = eval_pool(o.assemblies, o.seed + 7919)
    -- Each evaluation of the curve is seeded by its env step and leaves the training streams
    -- as they were, so a resumed run evaluates as the uninterrupted one.
    eval_fn = function(step, wall_s)
      local e = train.evaluate{pool = epool, layout = elayout, agent = agent,
                               episodes = o.curve_episodes or o.eval_episodes,
                               seed = o.seed + 7919, stream = step}
      curve[#curve + 1] = {step = step, wall_s = wall_s, success_rate = e.success_rate}
      local lo, hi = runlog.wilson(math.floor(e.success_rate * e.episodes + 0.5), e.episodes)
      print(string.format("  step %d: evaluation success %.3f (%d episodes, 95%% CI %.2f-%.2f)", step,
                          e.success_rate, e.episodes, lo, hi))
      return e
    end
  end
  local summary = train.run{pool = pool, layout = layout, agent = agent, steps = o.steps,
                            start_step = start_step, reward = reward, meta = meta,
                            curriculum = curricula, utd = o.utd, out = o.out, log = log,
                            -- Wall-clock counts from process start (demonstrations, expert
                            -- rollouts and pretraining included), plus earlier sittings.
                            log_every = o.log_every, wall_offset = (wall0 or 0) + iwm.clock(),
                            seed_updates = o.seed_updates, checkpoint_every = o.checkpoint_every,
                            eval_every = eval_fn and o.eval_every or nil, on_eval = eval_fn,
                            observation = observation, loop = loop}
  if o.out then
    train.checkpoint(o.out .. "/checkpoint", agent, {step = summary.steps, curricula = curricula,
                                                      wall_s = summary.wall_s, meta = meta,
                                                      observation = observation, loop = summary.loop})
  end
  local evals = {}
  -- Rank 0 evaluates and reports; the other ranks are done.
  for _, name in ipairs(rank == 0 and (o.eval_order or {"train"}) or {}) do
    local list = name == "train" and o.assemblies or o.eval_sets[name]
    if list and #list > 0 then
      local epool, elayout = eval_pool(list, o.seed + 104729)
      print(string.format("evaluating on %s (%d assemblies, %d episodes each)", name, #list, o.eval_episodes))
      local te = iwm.clock()
      evals[name] = train.evaluate{pool = epool, layout = elayout, agent = agent, episodes = o.eval_episodes}
      evals[name].seconds = iwm.clock() - te
    end
  end
  summary.seconds = iwm.clock() - t0
  summary.curve = curve
  return {summary = summary, evals = evals, agent = agent, eval_order = o.eval_order or {"train"},
          observation = observation}
end

function recipe.flags(extra)
  local f = {
    automate = {"", "AutoMate directory (default: our generated set)"},
    scene = {"", "scene file (a Lua table as scenes/automate.lua; default: AutoMate's values)"},
    reward = {"", "reward: weights {distance=1, imitation=1, success=10, floor_m=, p0_m=, pmax_m=}, " ..
                  "a Lua function(terms, i, prev) of pool:step's terms, or a file returning either " ..
                  "(default: the paper's)"},
    steps = {2000, "environment steps (all envs together)"},
    preset = {"cpu", "agent preset: cpu (measured CPU training preset), 1M or 5M (TD-MPC2's, the paper's)"},
    camera = {"default", "camera mount: default, alt, or none (the blind ablation)"},
    noise = {false, "depth sensor noise (D435-like: relative Gaussian, edge and grazing dropout)"},
    curriculum = {"adaptive", "adaptive, inverse or none"},
    demos = {100, "disassembly demonstrations per assembly for the imitation term (AutoMate's 100; 0: none)"},
    demo_cache = {"out/demos", "where demonstrations are cached"},
    expert_episodes = {4, "scripted-expert episodes per env stored before training (0: none)"},
    expert_buffer = {"prior", "where expert episodes go: prior (own buffer, RLPD-style sampling) or online"},
    expert = {"observed", "the scripted expert: observed (acts on the agent's noisy observation) or oracle (true poses)"},
    socket_filter = {"", "the socket pose the policy sees: none (this step's noisy sample, AutoMate's), mean (the running mean since reset, ours: docs/sim.md) or table (the mean with the socket upright on the table); default: the scene's (none)"},
    pretrain = {500, "gradient updates on the expert episodes before online training"},
    eval_episodes = {20, "evaluation episodes per assembly at the end (hardest reset)"},
    eval_envs = {10, "parallel envs in an evaluation (divided among the assemblies)"},
    eval_every = {0, "evaluate every N env steps during training (0: only at the end)"},
    curve_episodes = {20, "episodes per assembly of each evaluation during training"},
    log_every = {1000, "env steps between diagnostics rows (train.csv)"},
    seed_updates = {100, "gradient updates once the seed steps are collected"},
    utd = {0.25, "gradient updates per env step"},
    seed = {1, "seed"},
    agent = {"", "agent overrides as a Lua table, e.g. {mlp_dim=64, num_samples=128}"},
    checkpoint_every = {2000, "env steps between checkpoints"},
    grad_precision = {"float32", "the gradients on the wire under mpirun: float32, or float16 (half the bytes, 11 significant bits: docs/distributed.md)"},
    resume = {"", "checkpoint directory to continue from"},
  }
  for k, v in pairs(extra or {}) do f[k] = v end
  return f
end

function recipe.options(o, assemblies)
  local r = {}
  for k, v in pairs(o) do r[k] = v end
  r.assemblies = assemblies
  r.steps = math.floor(o.steps)
  r.seed = math.floor(o.seed)
  r.demos = math.floor(o.demos)
  r.expert_episodes = math.floor(o.expert_episodes)
  if o.expert_buffer ~= "prior" and o.expert_buffer ~= "online" then
    error("--expert-buffer: expected prior or online (got '" .. tostring(o.expert_buffer) .. "')", 0)
  end
  if o.grad_precision ~= nil and o.grad_precision ~= "float32" and o.grad_precision ~= "float16" then
    error("--grad-precision: expected float32 or float16 (got '" .. tostring(o.grad_precision) .. "')", 0)
  end
  if not recipe.experts[o.expert] then
    error("--expert: expected oracle or observed (got '" .. tostring(o.expert) .. "')", 0)
  end
  if o.socket_filter ~= nil and o.socket_filter ~= "" and o.socket_filter ~= "none"
     and o.socket_filter ~= "mean" and o.socket_filter ~= "table" then
    error("--socket-filter: expected none, mean or table (got '" .. tostring(o.socket_filter) .. "')", 0)
  end
  r.pretrain = math.floor(o.pretrain)
  r.eval_episodes = math.floor(o.eval_episodes)
  r.eval_envs = math.floor(o.eval_envs)
  r.eval_every = math.floor(o.eval_every)
  r.curve_episodes = math.floor(o.curve_episodes)
  r.log_every = math.floor(o.log_every)
  r.seed_updates = math.floor(o.seed_updates)
  r.checkpoint_every = math.floor(o.checkpoint_every)
  r.overrides = recipe.table_flag(o.agent, "agent")
  r.eval_sets = {}
  r.load_start = recipe.load_average()
  return r
end

-- An output folder that cannot be written is a named error before any work: it surfaced only
-- at the first checkpoint or log flush, minutes into a run.
function recipe.check_out(dir, who)
  local probe = dir .. "/.iwm_write_probe"
  local ok, err = pcall(iwm.write_file, probe, "")
  if not ok then
    error(string.format("%s: --out '%s' is not writable (%s)", who or "recipe", dir, tostring(err)), 0)
  end
  os.remove(probe)
end

-- What a result needs beside it: the command, seed, env steps, wall-clock (the whole run
-- across --resume sittings, and this sitting's training and evaluation), threads and the
-- machine's load (1/5/15-minute averages at the start and the end).
function recipe.run_meta(o, res, extra)
  local m = {command = "iwm " .. table.concat(o.argv or {}, " "), seed = o.seed, preset = o.preset,
             camera = o.camera, curriculum = o.curriculum, env_steps = res.summary.steps,
             episodes = res.summary.episodes, wall_s = res.summary.wall_s,
             sitting_s = res.summary.seconds, threads = iwm.threads(),
             agent_threads = res.agent:info().threads, load_start = o.load_start,
             load_end = recipe.load_average(), demos = o.demos, expert_episodes = o.expert_episodes,
             expert_buffer = o.expert_buffer, pretrain = o.pretrain, utd = o.utd,
             reward = o.reward ~= "" and o.reward or nil, scene = o.scene ~= "" and o.scene or nil,
             expert = o.expert, socket_filter = res.observation and res.observation.socket_filter,
             agent = res.agent:info().config}
  for name, e in pairs(res.evals) do m["eval_" .. name .. "_s"] = e.seconds end
  for k, v in pairs(extra or {}) do m[k] = v end
  return m
end

-- A shipped policy: the agent's weights and config (no optimiser, buffers or target copy) and
-- recipe.json, which says how it was trained and what it expects (camera mount, image size,
-- depth noise, scene file, assembly), so evaluate.lua needs only the directory.
function recipe.export(dir, agent, meta)
  agent:save(dir, {training_state = false})
  local cfg = agent:info().config
  local m = {format = "insertionwm.specialist", camera = cfg.use_depth and (meta.camera or "default") or "none",
             image_size = cfg.image_size}
  for k, v in pairs(meta or {}) do if m[k] == nil then m[k] = v end end
  iwm.json.write(dir .. "/recipe.json", m, 2)
  return dir
end

-- What a checkpoint or exported policy expects: its recipe.json if it has one, else what the
-- agent's config implies (depth -> the default mount) and the socket filter a training
-- checkpoint's lua_state.json recorded.
function recipe.checkpoint_meta(dir, agent)
  local ok, m = pcall(iwm.json.read, dir .. "/recipe.json")
  if ok and type(m) == "table" then return m end
  local cfg = agent:info().config
  local ok_st, st = pcall(iwm.json.read, dir .. "/lua_state.json")
  local observation = ok_st and type(st) == "table" and type(st.observation) == "table" and st.observation or {}
  return {camera = cfg.use_depth and "default" or "none", image_size = cfg.image_size,
          socket_filter = observation.socket_filter}
end

local function print_header(o, what)
  print(string.format("%s: %d assemblies (%s .. %s), %d envs, %d steps, preset %s, camera %s, curriculum %s",
                      what, #o.assemblies, o.assemblies[1]:info().id, o.assemblies[#o.assemblies]:info().id,
                      #o.assemblies * (o.envs_per_assembly or 1), o.steps, o.preset, o.camera,
                      o.curriculum))
end
recipe.print_header = print_header

function recipe.report(res, out, meta)
  if train.rank() ~= 0 then return end
  local names = {}
  for _, name in ipairs(res.eval_order) do
    if res.evals[name] then names[#names + 1] = name end
  end
  if #names == 1 then
    train.report(res.summary, res.evals[names[1]], out, meta)
  else
    local top = {meta = meta or {}, training = {steps = res.summary.steps, episodes = res.summary.episodes}}
    for _, name in ipairs(names) do
      print("\n" .. (name == "train" and "seen (train)" or name == "test" and "unseen (test, zero-shot)" or name) .. ":")
      train.report(name == "train" and res.summary or nil, res.evals[name], out and (out .. "/" .. name), meta)
      top[name] = {success_rate = res.evals[name].success_rate, episodes = res.evals[name].episodes}
    end
    if out then iwm.json.write(out .. "/report.json", top) end
  end
end

return recipe
