-- Online training of a TD-MPC2 agent on a pool of insertion envs, and its evaluation.
-- Lua owns the loop (what runs when); every inner loop is C++: pool:step (physics, camera,
-- terms, all envs in parallel), agent:act (one MPPI call for all envs), agent:update.
--   local train = require("iwm.train")
--   train.pool{assemblies=, envs_per_assembly=, scene=, seed=, camera=, image_size=, noise=,
--              demos=}
--                       -> pool, layout {ids = {...}, env_ids = {id of env i}, camera=}
--                       assemblies: iwm.assets Assemblies (or iwm.sim ones); camera: a mount
--                       name ("default", "alt") or false for the blind ablation; image_size:
--                       the square depth image (the agent's image_size; default the camera
--                       file's); demos: a table id -> Demos for the imitation term
--   train.observe(pool, layout)   the agent's observation {prop=, depth=} of the whole pool
--   train.run{pool=, layout=, agent=, steps=, reward=, curriculum=, utd=, seed_updates=,
--             out=, checkpoint_every=, eval_every=, on_eval=, policy=, learn=, label=,
--             prior=, log=, log_every=, wall_offset=, meta=, observation=, loop=}
--                       trains for `steps` env steps (all envs together) and returns a
--                       summary (summary.loop: the loop's state at the end, for the
--                       caller's last checkpoint); writes out/checkpoint (full state,
--                       atomic) about every checkpoint_every env steps, at the first step
--                       from there on at which every env has just begun an episode (envs
--                       run in step: at most one episode later), so that the checkpoint
--                       holds the whole run's state and a resume continues it bit for bit
--                       (loop: what train.resume returned; every env's episode is replayed
--                       from its reset record, pool:replay_resets). Envs out of step (one
--                       diverged) are checkpointed at once; a resume from such a checkpoint,
--                       from a last one taken mid-episode, or with a pool of another size
--                       starts from freshly reset envs (and says so). log: an
--                       iwm.runlog that gets every episode, a diagnostics row every
--                       log_every env steps (losses, Q, gradient norms, planner std, the
--                       time split plan / update / physics / render / Lua / eval) and each
--                       evaluation, and writes its CSV and SVG files as the run goes.
--                       on_eval(step, wall_s) runs every eval_every steps and may return
--                       train.evaluate's table (logged); policy(obs) -> actions replaces
--                       agent:act (scripted experts); learn=false stores transitions without
--                       updating; prior=true stores them in the agent's prior-data buffer;
--                       observation: the scene's observation options, kept in checkpoints
--   train.evaluate{pool=, layout=, agent=, episodes=, seed=, stream=}
--                       success per assembly over `episodes` episodes each, from the hardest
--                       reset (the full initial-state distribution), planner in eval mode.
--                       seed: the evaluation's own streams (env i restarts at Rng(seed,
--                       4097 stream + i), the planner at Rng(seed, 4097 stream), and the
--                       agent's acting stream is put back after), so an evaluation depends
--                       on the weights and (seed, stream) alone and leaves training as it
--                       was; without seed the envs and the planner continue their streams
--   train.report(summary, eval, out)   writes out/report.json, out/success.svg, and prints
--                       the success-rate table
--   train.rank()        -> this process's rank and the number of ranks (0, 1 without mpirun)
--   train.checkpoint(dir, agent, state) / train.resume(dir) -> agent, step, curricula, wall_s,
--                       meta, observation, loop (state.meta: a table the caller keeps with the
--                       checkpoint, e.g. the flags a resume must repeat; state.observation:
--                       the scene's observation options; state.loop: train.run's loop state,
--                       summary.loop for a last checkpoint; train.run{meta=, observation=}
--                       saves all three at each checkpoint). Rank r > 0 of a multi-rank run
--                       writes and reads <dir>.rank<r> (its own buffer, RNG streams and
--                       curricula); rank 0 and a single rank use dir itself
local reward_lib = require("iwm.reward")
local train_state = require("iwm.train_state")
local plot = require("iwm.plot")
local runlog = require("iwm.runlog")

local train = {}

train.rank = train_state.rank
train.checkpoint = train_state.checkpoint
train.resume = train_state.resume

local function sim_assembly(a)
  if iwm.assets and type(a) == "userdata" and tostring(a):find("iwm.assets") then
    return iwm.sim.assembly(a), a:info()
  end
  return a, (a.info and a:info()) or {}
end

-- The most envs one pool may hold (all assemblies' envs together): iwm.sim.pool's own limit,
-- checked here before the list of 1e9 entries a wrong --envs asks for is built.
train.max_envs = 4096

function train.pool(o)
  iwm.check_options(o, {assemblies = "table", envs_per_assembly = "integer?", scene = "any?",
                        seed = "integer?", camera = "any?", noise = "boolean?", demos = "table?",
                        image_size = "integer?"},
                    "train.pool")
  local per = o.envs_per_assembly or 1
  -- Bounded before the list is built (each env is a Simbody system of a few MB).
  if per < 1 or #o.assemblies < 1 or per * #o.assemblies > train.max_envs then
    error(string.format("train.pool: envs_per_assembly x #assemblies must be in 1..%d (got %d x %d)",
                        train.max_envs, per, #o.assemblies), 2)
  end
  local list, env_ids, ids, dists, demos = {}, {}, {}, {}, {}
  for k, a in ipairs(o.assemblies) do
    local sa, info = sim_assembly(a)
    local id = info.id or string.format("%05d", k)
    ids[#ids + 1] = id
    dists[id] = info.disassembly_dist_m or info.disassembly_distance_m or info.disassembly_dist
    for _ = 1, per do
      list[#list + 1] = sa
      env_ids[#env_ids + 1] = id
      if o.demos and o.demos[id] then demos[#list] = o.demos[id] end
    end
  end
  local pool = iwm.sim.pool{assemblies = list, scene = o.scene, seed = o.seed or iwm.seed()}
  for i, d in pairs(demos) do pool:env(i):set_demos(d) end
  local layout = {ids = ids, env_ids = env_ids, camera = nil, disassembly = dists}
  if o.camera ~= false then
    local cam = iwm.render.camera{mount = o.camera or "default", noise = o.noise or false,
                                  width = o.image_size, height = o.image_size}
    pool:set_camera(cam)
    layout.camera = cam
  end
  for i = 1, pool:size() do
    local spec = pool:env(i):reset_spec()
    layout.disassembly[env_ids[i]] = layout.disassembly[env_ids[i]] or spec.hardest
  end
  return pool, layout
end

function train.observe(pool, layout, prop)
  return {prop = prop or pool:obs(), depth = layout.camera and pool:depth() or nil}
end

local function fill(n, v)
  local t = {}
  for i = 1, n do t[i] = v end
  return t
end

-- Sets each env's reset distribution from its assembly's curriculum.
local function apply_curricula(pool, layout, curricula)
  for i = 1, pool:size() do
    local c = curricula[layout.env_ids[i]]
    if c then pool:env(i):set_reset(c:reset_range()) end
  end
end

-- Mean of the numeric fields of a list of update-statistics tables.
local function mean_stats(list)
  local out, n = {}, #list
  if n == 0 then return out end
  for _, st in ipairs(list) do
    for k, v in pairs(st) do out[k] = (out[k] or 0) + v / n end
  end
  return out
end

local function mean_level(curricula)
  local s, n = 0, 0
  for _, c in pairs(curricula) do s, n = s + c:level(), n + 1 end
  return n > 0 and s / n or 0 / 0
end

function train.run(o)
  iwm.check_options(o, {pool = "userdata", layout = "table", agent = "userdata", steps = "integer",
                        reward = "function?", curriculum = "table?", utd = "number?",
                        seed_updates = "integer?", out = "string?", checkpoint_every = "integer?",
                        log_every = "integer?", start_step = "integer?", on_episode = "function?",
                        eval_every = "integer?", on_eval = "function?", policy = "function?",
                        learn = "boolean?", label = "string?", prior = "boolean?", log = "table?",
                        wall_offset = "number?", meta = "table?", observation = "table?",
                        loop = "table?"},
                    "train.run")
  local pool, layout, agent = o.pool, o.layout, o.agent
  local n = pool:size()
  local A = iwm.sim.action_dim
  local reward = o.reward or reward_lib.composite{}
  local curricula = o.curriculum or {}
  local utd = o.utd or 0.25
  local updates_per_step = math.max(1, math.floor(utd * n + 0.5))
  local seed_steps = agent:info().config.seed_steps
  local out = o.out
  local log = o.log
  local log_every = o.log_every or 1000
  local prior = o.prior or nil
  -- Under mpirun with N > 1 ranks every rank runs this loop on its own pool; the logs and
  -- counters are the job's (reduced at each log row: env steps, episodes, training success
  -- and env steps/s of all ranks; the other ranks' episode rows gathered to rank 0, env
  -- = r * pool size + i), and on_eval gets the job's env step. Timing splits are rank 0's.
  local rank, ranks = train.rank()
  local remote = {}  -- rank r > 0: episode rows not yet sent to rank 0
  local episodes0 = log and log:episode_count() or 0  -- logged by earlier sittings
  for _, k in ipairs({"log_every", "eval_every"}) do
    if o[k] and o[k] < 1 then error(string.format("train.run: %s must be >= 1 (got %d)", k, o[k]), 0) end
  end
  -- checkpoint_every = 0: no checkpoints during the run (a caller may still save at the end).
  if o.checkpoint_every and o.checkpoint_every < 0 then
    error(string.format("train.run: checkpoint_every must be >= 0 (got %d)", o.checkpoint_every), 0)
  end
  if out then os.execute("mkdir -p '" .. out .. "'") end

  -- A resume from a checkpoint taken when every env had just begun an episode replays those
  -- resets: the envs, and the agent's buffer (which holds their first observations already),
  -- are where the earlier sitting had them. Otherwise the envs start afresh.
  local loop = o.loop
  local exact = loop ~= nil and loop.exact == true and type(loop.envs) == "table" and #loop.envs == n
                and type(loop.ranges) == "table" and #loop.ranges == n
  local step = o.start_step or 0
  local prop
  if exact then
    if log and loop.partial_row then log:drop_train_rows(step * ranks) end
    prop = pool:replay_resets(loop.envs)
    -- Each env's reset distribution as it was (an env takes its curriculum's new range when
    -- its own episode moved it, so envs of one assembly may differ).
    for i, r in ipairs(loop.ranges) do
      pool:env(i):set_reset{disp_min = r.disp_min, disp_max = r.disp_max, xy_noise = r.xy_noise,
                            socket_random = r.socket_random}
    end
  else
    if loop then
      print(string.format("train.run: %s: this sitting starts from freshly reset envs, so it does not "
                          .. "continue the earlier run bit for bit",
                          not loop.exact and "the checkpoint was taken mid-episode"
                          or string.format("the checkpoint's pool had %d envs, this one has %d",
                                           type(loop.envs) == "table" and #loop.envs or 0, n)))
    end
    apply_curricula(pool, layout, curricula)
    prop = pool:reset()
    agent:observe{obs = train.observe(pool, layout, prop), first = fill(n, true), prior = prior}
  end
  local prev_r, ep_return, ep_len, ep_success = fill(n, 0), fill(n, 0), fill(n, 0), fill(n, false)
  local episodes, rows = 0, {}
  -- The last 50 episodes' successes, the last evaluation and the update statistics of the
  -- open log interval carry over an exact resume (the train.csv columns of both sittings are
  -- then the uninterrupted run's, timing aside).
  local successes_recent = exact and loop.successes_recent or {}
  local last_losses = {}
  local seeded = step > seed_steps
  local learn = o.learn ~= false
  local after_eval = nil
  local last_eval = exact and loop.last_eval or nil
  -- Time split (seconds) of the current log interval, and its update statistics.
  local clock = iwm.clock
  local t_start = clock()
  local wall0 = o.wall_offset or 0
  local acc = {plan = 0, update = 0, pool = 0, eval = 0}
  local interval_t0, interval_step = t_start, step
  local timings0 = pool:timings()
  local stats = exact and loop.stats or {}
  local function recent_rate()
    local sr = 0
    for _, v in ipairs(successes_recent) do sr = sr + v end
    return #successes_recent > 0 and sr / #successes_recent or 0
  end
  -- All ranks call this at the same steps (it reduces over them when N > 1).
  local function log_row()
    local now = clock()
    local dn = math.max(step - interval_step, 1)
    local job = {episodes = episodes, success_rate = recent_rate(),
                 steps_per_s = dn / math.max(now - interval_t0 - acc.eval, 1e-9)}
    if ranks > 1 then
      local sr = 0
      for _, v in ipairs(successes_recent) do sr = sr + v end
      local t = iwm.dist.allreduce({episodes, sr, #successes_recent, job.steps_per_s})
      job = {episodes = math.floor(t[1] + 0.5), success_rate = t[3] > 0 and t[2] / t[3] or 0,
             steps_per_s = t[4]}
      local got = iwm.dist.gather(remote, 0)
      remote = {}
      if log then
        for r = 2, #got do
          for _, e in ipairs(got[r]) do log:episode(e) end
        end
        log:order_episodes()
      end
    end
    local tm = pool:timings()
    local phys, rend = tm.physics_s - timings0.physics_s, tm.render_s - timings0.render_s
    -- The pool's worker time split in the proportion measured, scaled to its wall time.
    local pool_share = (phys + rend) > 0 and acc.pool / (phys + rend) or 0
    local interval = now - interval_t0
    local m = mean_stats(stats)
    local info = agent:info()
    local row = {env_step = step * ranks, wall_s = wall0 + now - t_start,
                 episodes = episodes0 + job.episodes,
                 train_success = job.success_rate, curriculum_level = mean_level(curricula),
                 updates = info.updates, plan_std = info.plan_std,
                 plan_s = acc.plan / dn, update_s = acc.update / dn, physics_s = phys * pool_share / dn,
                 render_s = rend * pool_share / dn, eval_s = acc.eval / dn,
                 lua_s = math.max(0, interval - acc.plan - acc.update - acc.pool - acc.eval) / dn,
                 steps_per_s = job.steps_per_s}
    for _, k in ipairs({"consistency_loss", "reward_loss", "value_loss", "termination_loss", "pi_loss",
                        "pi_entropy", "pi_scaled_entropy", "q_mean", "td_target_mean", "pi_scale",
                        "bc_loss", "grad_norm", "pi_grad_norm"}) do
      row[k] = m[k]
    end
    if log then
      log:train(row)
      log:flush()
    end
    acc = {plan = 0, update = 0, pool = 0, eval = 0}
    interval_t0, interval_step, timings0, stats = now, step, tm, {}
  end
  -- One evaluation, logged: every eval_every env steps, and at step 0 of a fresh run (the
  -- untrained agent, after any pretraining on prior data).
  local function evaluate_now()
    local te = clock()
    local e = o.on_eval(step * ranks, wall0 + te - t_start)
    acc.eval = acc.eval + (clock() - te)
    if type(e) == "table" and e.success_rate then
      last_eval = e.success_rate
      if log then
        log:eval{env_step = step * ranks, wall_s = wall0 + te - t_start, episodes = e.episodes,
                 successes = math.floor(e.success_rate * e.episodes + 0.5)}
        log:flush()
      end
    end
    -- The evaluation acted on the planner's warm starts: start fresh ones.
    after_eval = fill(n, true)
  end
  if o.on_eval and o.eval_every and step == 0 then evaluate_now() end
  -- The loop's state for a checkpoint now; exact when every env (of every rank) has just
  -- begun an episode. in_step: all envs (of all ranks) are at the same step of their episodes.
  local function loop_state()
    local aligned, in_step = 1, 1
    for i = 1, n do
      if ep_len[i] ~= 0 then aligned = 0 end
      if ep_len[i] ~= ep_len[1] then in_step = 0 end
    end
    if ranks > 1 then
      -- Sums only, so every rank reaches the same answer: the ranks' first envs are at one
      -- episode step iff N sum(x^2) = (sum x)^2 (exact: small integers in float64).
      local t = iwm.dist.allreduce({aligned, in_step, ep_len[1], ep_len[1] * ep_len[1]})
      aligned = t[1] == ranks and 1 or 0
      in_step = (t[2] == ranks and ranks * t[4] == t[3] * t[3]) and 1 or 0
    end
    local st = {exact = aligned == 1, in_step = in_step == 1}
    if st.exact then
      st.envs, st.ranges = pool:reset_records(), {}
      for i = 1, n do
        local r = pool:env(i):reset_spec()
        st.ranges[i] = {disp_min = r.disp_min, disp_max = r.disp_max, xy_noise = r.xy_noise,
                        socket_random = r.socket_random}
      end
      st.successes_recent, st.last_eval = successes_recent, last_eval
      st.stats = {}
      for k, row in ipairs(stats) do
        st.stats[k] = {}
        for key, v in pairs(row) do
          if v == v and v ~= math.huge and v ~= -math.huge then st.stats[k][key] = v end
        end
      end
    end
    return st
  end
  local checkpoint_due = false
  -- The progress line is the job's: rank 0 shows every rank's env steps (ranks step in lock
  -- step); episodes and success are rank 0's own. Other ranks show none.
  local label = o.label or "train"
  if ranks > 1 then label = string.format("%s (%d ranks; episodes, success: rank 0)", label, ranks) end
  local p = rank == 0 and iwm.progress{total = o.steps * ranks, label = label}
            or {update = function() end, finish = function() end}
  while step < o.steps do
    local obs = train.observe(pool, layout, prop)
    local actions
    local t0 = clock()
    if o.policy then
      actions = o.policy(obs)
    else
      actions = agent:act(obs, after_eval and {first = after_eval} or nil)
      after_eval = nil
    end
    local t1 = clock()
    local next_prop, terms = pool:step(actions)
    local t2 = clock()
    acc.plan, acc.pool = acc.plan + (t1 - t0), acc.pool + (t2 - t1)
    local rewards, first = {}, fill(n, false)
    for i = 1, n do
      local r = reward(terms, i, prev_r[i])
      prev_r[i] = r
      rewards[i] = r
      ep_return[i] = ep_return[i] + r
      ep_len[i] = ep_len[i] + 1
      ep_success[i] = ep_success[i] or (terms.success_any[i] == true or terms.success_any[i] == 1)
    end
    step = step + n
    -- Envs that ended were reset by the pool: their last transition ends at the final
    -- observation the pool kept before the reset (pool:final_obs / final_depth) and is stored
    -- first; then their row in the batch holds the new first observation (first = true; the
    -- buffer ignores the action and reward of such rows).
    local ended = {}
    for i = 1, n do
      local done = terms.done[i] == true or terms.done[i] == 1
      if done then
        ended[#ended + 1] = i
        first[i] = true
        episodes = episodes + 1
        local id = layout.env_ids[i]
        local cur = curricula[id]
        local level = cur and cur:level() or 1
        local moved = cur and cur:record(ep_success[i]) or false
        local reason = terms.reason and terms.reason[i] or ""
        local limit_steps = terms.step_limit_steps and terms.step_limit_steps[i] or 0
        rows[#rows + 1] = {episodes, step, i, id, ep_success[i] and 1 or 0, ep_return[i], ep_len[i],
                           level, reason, limit_steps}
        local row = {env_step = step * ranks, env = rank * n + i, assembly = id,
                     success = ep_success[i], ret = ep_return[i], length = ep_len[i],
                     level = level, reason = reason, step_limit_steps = limit_steps}
        if log then log:episode(row) elseif rank > 0 then remote[#remote + 1] = row end
        successes_recent[#successes_recent + 1] = ep_success[i] and 1 or 0
        if #successes_recent > 50 then table.remove(successes_recent, 1) end
        if o.on_episode then o.on_episode(i, id, ep_success[i], ep_return[i]) end
        if moved then pool:env(i):set_reset(cur:reset_range()) end
        ep_return[i], ep_len[i], ep_success[i], prev_r[i] = 0, 0, false, 0
      end
    end
    if #ended > 0 then
      local fa, fr = {}, {}
      for k, i in ipairs(ended) do
        fa[k] = type(actions[1]) == "table" and actions[i] or table.move(actions, A * (i - 1) + 1, A * i, 1, {})
        fr[k] = rewards[i]
      end
      agent:observe{obs = {prop = pool:final_obs(ended),
                           depth = layout.camera and pool:final_depth(ended) or nil},
                    action = fa, reward = fr, term = fill(#ended, 0), first = fill(#ended, false),
                    envs = ended, prior = prior}
    end
    agent:observe{obs = train.observe(pool, layout, next_prop), action = actions, reward = rewards,
                  term = fill(n, 0), first = first, prior = prior}
    if learn and step > seed_steps then
      local k = updates_per_step
      if not seeded then
        k = o.seed_updates or math.min(seed_steps, 200)
        seeded = true
      end
      if k > 0 then
        local t3 = clock()
        last_losses = agent:update(k)
        acc.update = acc.update + (clock() - t3)
        stats[#stats + 1] = last_losses
      end
    end
    prop = next_prop
    local lvl = mean_level(curricula)
    p:update(math.min(step, o.steps) * ranks, string.format("episodes %d  success(last 50) %.2f%s%s", episodes,
                                                    recent_rate(),
                                                    lvl == lvl and string.format("  level %.2f", lvl) or "",
                                                    last_eval and string.format("  eval %.2f", last_eval) or ""))
    if (log or ranks > 1) and step % log_every < n then log_row() end
    if out and (o.checkpoint_every or 0) > 0 and step % o.checkpoint_every < n then checkpoint_due = true end
    if checkpoint_due then
      local st = loop_state()
      if st.exact or not st.in_step then
        train.checkpoint(out .. "/checkpoint", agent, {step = step, curricula = curricula,
                                                        wall_s = wall0 + clock() - t_start,
                                                        meta = o.meta, observation = o.observation,
                                                        loop = st})
        checkpoint_due = false
      end
    end
    if o.on_eval and o.eval_every and step % o.eval_every < n then evaluate_now() end
  end
  p:finish()
  -- The state for the caller's last checkpoint is taken before the sitting's closing log row
  -- (an interval cut short at the end): a resume drops that row and goes on with the open
  -- interval's statistics, as the uninterrupted run does.
  local final_loop = loop_state()
  final_loop.partial_row = (log ~= nil or ranks > 1) and step ~= interval_step
  if final_loop.partial_row then log_row() end
  if log then
    log:flush()
  elseif out and train.rank() == 0 then
    plot.write_csv(out .. "/episodes.csv", runlog.EPISODE_COLUMNS, rows)
  end
  return {steps = step, episodes = episodes, rows = rows, losses = last_losses,
          curricula = curricula, wall_s = wall0 + clock() - t_start, last_eval = last_eval,
          loop = final_loop}
end

function train.evaluate(o)
  iwm.check_options(o, {pool = "userdata", layout = "table", agent = "userdata",
                        episodes = "integer?", seed = "integer?", stream = "integer?"},
                    "train.evaluate")
  local pool, layout, agent = o.pool, o.layout, o.agent
  local n = pool:size()
  local want = o.episodes or 10
  local act_stream = nil
  if o.seed then
    local stream = o.stream or 0
    if o.seed < 0 or stream < 0 then
      error(string.format("train.evaluate: seed and stream must be >= 0 (got %d, %d)", o.seed, stream), 2)
    end
    for i = 1, n do pool:env(i):set_seed(o.seed, 4097 * stream + i) end
    act_stream = agent:act_stream()
    agent:set_act_seed(o.seed, 4097 * stream)
  end
  -- Hardest reset: the full initial-state distribution.
  for i = 1, n do
    local spec = pool:env(i):reset_spec()
    pool:env(i):set_reset{disp_min = spec.hardest, disp_max = spec.hardest}
  end
  local prop = pool:reset()
  local per = {}
  for _, id in ipairs(layout.ids) do per[id] = {episodes = 0, successes = 0} end
  local ep_success, first = fill(n, false), fill(n, true)
  local remaining = 0
  for _, id in ipairs(layout.ids) do remaining = remaining + want end
  local p = iwm.progress{total = remaining, label = "evaluate"}
  local done_count = 0
  while done_count < remaining do
    local actions = agent:act(train.observe(pool, layout, prop), {eval = true, first = first})
    local next_prop, terms = pool:step(actions)
    first = fill(n, false)
    for i = 1, n do
      local id = layout.env_ids[i]
      ep_success[i] = ep_success[i] or (terms.success_any[i] == true or terms.success_any[i] == 1)
      if terms.done[i] == true or terms.done[i] == 1 then
        first[i] = true
        local r = per[id]
        if r.episodes < want then
          r.episodes = r.episodes + 1
          if ep_success[i] then r.successes = r.successes + 1 end
          done_count = done_count + 1
          p:update(done_count)
        end
        ep_success[i] = false
      end
    end
    prop = next_prop
  end
  p:finish()
  if act_stream then agent:act_stream(act_stream) end
  local total_s, total_e = 0, 0
  for _, r in pairs(per) do
    r.rate = r.successes / math.max(r.episodes, 1)
    total_s, total_e = total_s + r.successes, total_e + r.episodes
  end
  return {per_assembly = per, success_rate = total_s / math.max(total_e, 1), episodes = total_e}
end

function train.report(summary, eval, out, meta)
  local ids = {}
  for id in pairs(eval.per_assembly) do ids[#ids + 1] = id end
  table.sort(ids)
  print(string.format("\n%-10s %9s %9s %8s", "assembly", "episodes", "successes", "rate"))
  local labels, values, csv = {}, {}, {}
  for _, id in ipairs(ids) do
    local r = eval.per_assembly[id]
    print(string.format("%-10s %9d %9d %7.1f%%", id, r.episodes, r.successes, 100 * r.rate))
    labels[#labels + 1] = id; values[#values + 1] = r.rate
    csv[#csv + 1] = {id, r.episodes, r.successes, r.rate}
  end
  print(string.format("%-10s %9d %9s %7.1f%%", "all", eval.episodes, "", 100 * eval.success_rate))
  if out then
    plot.write_csv(out .. "/success.csv", {"assembly", "episodes", "successes", "rate"}, csv)
    plot.bars{path = out .. "/success.svg", title = "evaluation success rate (hardest reset)",
              ylabel = "success rate", labels = labels, values = values, ymin = 0, ymax = 1}
    iwm.json.write(out .. "/report.json", {meta = meta or {}, evaluation = eval,
                                           training = summary and {steps = summary.steps,
                                                                   episodes = summary.episodes} or nil})
    print("report: " .. out .. "/report.json, " .. out .. "/success.svg")
  end
end

return train
