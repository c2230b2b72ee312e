-- A training run's logs as they go: CSV tables and SVG plots in the run's output folder,
-- rewritten atomically at every flush, so a killed run leaves its curves so far and a
-- resumed run continues them (rows past the checkpoint's step are dropped on resume).
--   local runlog = require("iwm.runlog")
--   local log = runlog.new{dir=, resume_step=, label=}
--   log:episode{env_step=, env=, assembly=, success=, ret=, length=, level=, reason=}
--   log:order_episodes()  sorts the episode rows by env step and env (rows gathered from
--                       other ranks), numbering them again
--   log:train{...}      one diagnostics row (runlog.TRAIN_COLUMNS; missing values are blank)
--   log:drop_train_rows(from)   drops the diagnostics rows at env_step >= from
--   log:eval{env_step=, wall_s=, episodes=, successes=}   one evaluation point (hardest reset)
--   log:flush()         writes every CSV and SVG (below)
--   log:wall_offset()   wall-clock seconds already spent by the run before this sitting
--   runlog.wilson(k, n) the 95% Wilson interval of a success rate
-- Files: episodes.csv (one row per finished training episode), train.csv (diagnostics every
-- log interval: success, curriculum, every loss term, Q and TD targets, gradient norms, the
-- planner's std, the time split of a step), eval.csv (success from the hardest reset with
-- its 95% interval), curve.svg and curve_wall.svg (evaluation success against env steps and
-- wall-clock), training.svg (training success and curriculum level), losses.svg,
-- values.svg, time.svg (seconds per env step by part).
local plot = require("iwm.plot")

local runlog = {}
local Log = {}
Log.__index = Log

runlog.EPISODE_COLUMNS = {"episode", "env_step", "env", "assembly", "success", "return", "length",
                          "curriculum_level", "end_reason", "step_limit_steps"}
runlog.TRAIN_COLUMNS = {
  "env_step", "wall_s", "episodes", "train_success", "curriculum_level", "updates",
  "consistency_loss", "reward_loss", "value_loss", "termination_loss", "pi_loss", "pi_entropy",
  "pi_scaled_entropy", "q_mean", "td_target_mean", "pi_scale", "bc_loss", "grad_norm", "pi_grad_norm",
  "plan_std", "plan_s", "update_s", "physics_s", "render_s", "lua_s", "eval_s", "steps_per_s",
}
runlog.EVAL_COLUMNS = {"env_step", "wall_s", "episodes", "successes", "success_rate", "ci_lo", "ci_hi"}

function runlog.wilson(k, n)
  if n <= 0 then return 0, 1 end
  local z = 1.959964
  local p = k / n
  local den = 1 + z * z / n
  local c = (p + z * z / (2 * n)) / den
  local h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
  return math.max(0, c - h), math.min(1, c + h)
end

-- Rows of an existing CSV as tables keyed by column, keeping those at or before `step`.
local function load_rows(path, step)
  local f = io.open(path, "r")
  if not f then return {} end
  f:close()
  local ok, t = pcall(plot.read_csv, path)
  if not ok then
    iwm.log.warn("runlog: cannot read " .. path .. " (" .. tostring(t) .. "); starting it anew")
    return {}
  end
  local out = {}
  for _, r in ipairs(t.rows) do
    if step == nil or (tonumber(r.env_step) or math.huge) <= step then out[#out + 1] = r end
  end
  return out
end

function runlog.new(o)
  iwm.check_options(o, {dir = "string", resume_step = "integer?", label = "string?"}, "runlog.new")
  os.execute("mkdir -p '" .. o.dir .. "'")
  local self = setmetatable({dir = o.dir, label = o.label or "run", episodes = {}, trains = {},
                             evals = {}}, Log)
  if o.resume_step then
    self.episodes = load_rows(o.dir .. "/episodes.csv", o.resume_step)
    self.trains = load_rows(o.dir .. "/train.csv", o.resume_step)
    self.evals = load_rows(o.dir .. "/eval.csv", o.resume_step)
  end
  return self
end

function Log:wall_offset()
  local last = self.trains[#self.trains]
  return last and tonumber(last.wall_s) or 0
end

function Log:episode_count() return #self.episodes end

function Log:episode(r)
  self.episodes[#self.episodes + 1] = {
    episode = #self.episodes + 1, env_step = r.env_step, env = r.env, assembly = r.assembly,
    success = r.success and 1 or 0, ["return"] = r.ret, length = r.length,
    curriculum_level = r.level, end_reason = r.reason or "", step_limit_steps = r.step_limit_steps}
end

-- Orders the episode rows by env step, then env (rows gathered from other ranks arrive
-- after rank 0's own of the same interval), and numbers them again.
function Log:order_episodes()
  table.sort(self.episodes, function(a, b)
    local sa, sb = tonumber(a.env_step), tonumber(b.env_step)
    if sa ~= sb then return sa < sb end
    return tonumber(a.env) < tonumber(b.env)
  end)
  for i, r in ipairs(self.episodes) do r.episode = i end
end

function Log:train(r) self.trains[#self.trains + 1] = r end

-- Drops the diagnostics rows at env_step >= from (a sitting's closing row, which an exact
-- resume writes again as the uninterrupted run's).
function Log:drop_train_rows(from)
  local kept = {}
  for _, r in ipairs(self.trains) do
    if tonumber(r.env_step) < from then kept[#kept + 1] = r end
  end
  self.trains = kept
end

function Log:eval(r)
  local lo, hi = runlog.wilson(r.successes, r.episodes)
  self.evals[#self.evals + 1] = {env_step = r.env_step, wall_s = r.wall_s, episodes = r.episodes,
                                 successes = r.successes,
                                 success_rate = r.successes / math.max(r.episodes, 1),
                                 ci_lo = lo, ci_hi = hi}
end

local function as_rows(list, cols)
  local rows = {}
  for i, r in ipairs(list) do
    local row = {}
    for k, c in ipairs(cols) do row[k] = r[c] end
    rows[i] = row
  end
  return rows
end

local function column(list, name, scale)
  local x = {}
  for i, r in ipairs(list) do
    local v = tonumber(r[name])
    x[i] = v and v * (scale or 1) or 0 / 0
  end
  return x
end

function Log:flush()
  local d = self.dir
  plot.write_csv(d .. "/episodes.csv", runlog.EPISODE_COLUMNS, as_rows(self.episodes, runlog.EPISODE_COLUMNS))
  plot.write_csv(d .. "/train.csv", runlog.TRAIN_COLUMNS, as_rows(self.trains, runlog.TRAIN_COLUMNS))
  plot.write_csv(d .. "/eval.csv", runlog.EVAL_COLUMNS, as_rows(self.evals, runlog.EVAL_COLUMNS))
  local ev, tr = self.evals, self.trains
  if #ev > 0 then
    local steps, rate, lo, hi = column(ev, "env_step"), column(ev, "success_rate"),
                                column(ev, "ci_lo"), column(ev, "ci_hi")
    plot.lines{path = d .. "/curve.svg", title = self.label .. ": evaluation success (hardest reset, 95% CI)",
               xlabel = "env steps", ylabel = "success rate", ymin = 0, ymax = 1,
               series = {{name = "success", x = steps, y = rate, lo = lo, hi = hi}}}
    plot.lines{path = d .. "/curve_wall.svg",
               title = self.label .. ": evaluation success against wall-clock (95% CI)",
               xlabel = "wall-clock (minutes)", ylabel = "success rate", ymin = 0, ymax = 1,
               series = {{name = "success", x = column(ev, "wall_s", 1 / 60), y = rate, lo = lo, hi = hi}}}
  end
  if #tr > 0 then
    local x = column(tr, "env_step")
    plot.lines{path = d .. "/training.svg", title = self.label .. ": training (curriculum resets)",
               xlabel = "env steps", ylabel = "rate / level", ymin = 0, ymax = 1,
               series = {{name = "training success (last 50 episodes)", x = x, y = column(tr, "train_success")},
                         {name = "curriculum level (mean over assemblies)", x = x,
                          y = column(tr, "curriculum_level")}}}
    local losses = {}
    for _, c in ipairs({"consistency_loss", "reward_loss", "value_loss", "pi_grad_norm", "grad_norm"}) do
      losses[#losses + 1] = {name = c, x = x, y = column(tr, c)}
    end
    plot.lines{path = d .. "/losses.svg", title = self.label .. ": losses and gradient norms (log scale)",
               xlabel = "env steps", ylabel = "value", ylog = true, series = losses}
    plot.lines{path = d .. "/values.svg", title = self.label .. ": Q, TD targets, policy",
               xlabel = "env steps", ylabel = "value",
               series = {{name = "q_mean", x = x, y = column(tr, "q_mean")},
                         {name = "td_target_mean", x = x, y = column(tr, "td_target_mean")},
                         {name = "pi_scale", x = x, y = column(tr, "pi_scale")},
                         {name = "pi_entropy", x = x, y = column(tr, "pi_entropy")}}}
    local parts = {}
    for _, c in ipairs({"plan_s", "update_s", "physics_s", "render_s", "lua_s", "eval_s"}) do
      parts[#parts + 1] = {name = c:gsub("_s$", "") .. " (s per env step)", x = x, y = column(tr, c)}
    end
    plot.lines{path = d .. "/time.svg", title = self.label .. ": where the time goes (per env step, each log interval)",
               xlabel = "env steps", ylabel = "seconds per env step", ymin = 0, series = parts}
  end
end

return runlog
