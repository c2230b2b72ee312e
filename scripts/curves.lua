-- Overlays the learning curves of runs (seeds, configurations): each group's mean success
-- from the hardest reset with its 95% confidence interval, against env steps and against
-- wall-clock, from each run folder's eval.csv (written by every training recipe as it goes).
--   iwm scripts/curves.lua --groups 'vision=out/s1,out/s2,out/s3;blind=out/b1,out/b2,out/b3'
--   iwm scripts/curves.lua --groups 'a=out/a' --out docs/figures/a --title "00001"
-- A group of several runs: mean over runs and the t interval of that mean (runs are taken at
-- the points where all of them were evaluated, the steps of the shortest); a single run: its
-- own points with their Wilson intervals. Writes OUT.csv (group, x, mean, lo, hi, runs),
-- OUT.svg (env steps), OUT_wall.svg (minutes of wall-clock) and OUT_thresholds.csv (the env
-- steps and minutes at which each group's mean first reached each --thresholds rate).
local cli = require("iwm.cli")
local plot = require("iwm.plot")

local o = cli.parse(arg or {...}, {
  groups = {"", "NAME=dir,dir,...;NAME=dir,... (run folders holding eval.csv)"},
  out = {"out/curves", "output path without extension"},
  title = {"evaluation success (hardest reset)", "plot title"},
  thresholds = {"0.5,0.8,0.9", "success rates whose first crossing is tabulated (OUT_thresholds.csv)"},
  markdown = {false, "also print the thresholds table as Markdown, with each group's speed (train.csv)"},
}, "usage: iwm scripts/curves.lua --groups 'name=dir1,dir2;other=dir3' [flags]")

-- Two-sided 95% Student t quantiles by degrees of freedom (df > 30: the normal's).
local T95 = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
             2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
             2.060, 2.056, 2.052, 2.048, 2.045, 2.042}

-- Mean env steps per second and update seconds per env step over a run's train.csv rows.
local function run_speed(dir)
  local ok, t = pcall(plot.read_csv, dir .. "/train.csv")
  if not ok then return nil end
  local n, sps, upd = 0, 0, 0
  for _, r in ipairs(t.rows) do
    local a, b = tonumber(r.steps_per_s), tonumber(r.update_s)
    if a and b and b > 0 then n, sps, upd = n + 1, sps + a, upd + b end
  end
  if n == 0 then return nil end
  return sps / n, upd / n
end

local function read_run(dir)
  local path = dir .. "/eval.csv"
  local ok, t = pcall(plot.read_csv, path)
  if not ok then error("curves.lua: cannot read " .. path .. " (" .. tostring(t) .. ")", 0) end
  local pts = {}
  for _, r in ipairs(t.rows) do
    pts[#pts + 1] = {step = tonumber(r.env_step), wall = tonumber(r.wall_s) / 60,
                     y = tonumber(r.success_rate), lo = tonumber(r.ci_lo), hi = tonumber(r.ci_hi)}
  end
  if #pts == 0 then error("curves.lua: " .. path .. " has no evaluation yet", 0) end
  return pts
end

-- Mean and 95% interval over runs at each evaluation index they all reached.
local function aggregate(runs)
  local n = math.huge
  for _, r in ipairs(runs) do n = math.min(n, #r) end
  local out = {}
  for i = 1, n do
    local xs, ws, ys = 0, 0, {}
    for _, r in ipairs(runs) do
      xs, ws = xs + r[i].step, ws + r[i].wall
      ys[#ys + 1] = r[i].y
    end
    local k = #runs
    local mean = 0
    for _, y in ipairs(ys) do mean = mean + y / k end
    local lo, hi
    if k == 1 then
      lo, hi = runs[1][i].lo, runs[1][i].hi
    else
      local var = 0
      for _, y in ipairs(ys) do var = var + (y - mean) ^ 2 / (k - 1) end
      local h = (T95[k - 1] or 1.96) * math.sqrt(var / k)
      lo, hi = math.max(0, mean - h), math.min(1, mean + h)
    end
    out[i] = {step = xs / k, wall = ws / k, mean = mean, lo = lo, hi = hi, runs = k}
  end
  return out
end

if o.groups == "" then
  io.stderr:write("curves.lua: --groups is required\n")
  os.exit(2)
end
local thresholds = {}
for t in o.thresholds:gmatch("[^,%s]+") do thresholds[#thresholds + 1] = tonumber(t) end
local series_s, series_w, rows, trows = {}, {}, {}, {}
for spec in o.groups:gmatch("[^;]+") do
  local name, dirs = spec:match("^%s*([^=]+)=(.+)$")
  if not name then
    io.stderr:write("curves.lua: a group must read NAME=dir,dir (got '" .. spec .. "')\n")
    os.exit(2)
  end
  local runs = {}
  local sps, upd, ns = 0, 0, 0
  for dir in dirs:gmatch("[^,]+") do
    runs[#runs + 1] = read_run(dir)
    local a, b = run_speed(dir)
    if a then sps, upd, ns = sps + a, upd + b, ns + 1 end
  end
  local agg = aggregate(runs)
  local label = #runs > 1 and string.format("%s (mean of %d, 95%% CI)", name, #runs) or name
  local s = {name = label, x = {}, y = {}, lo = {}, hi = {}}
  local w = {name = label, x = {}, y = {}, lo = {}, hi = {}}
  for i, p in ipairs(agg) do
    s.x[i], s.y[i], s.lo[i], s.hi[i] = p.step, p.mean, p.lo, p.hi
    w.x[i], w.y[i], w.lo[i], w.hi[i] = p.wall, p.mean, p.lo, p.hi
    rows[#rows + 1] = {name, p.step, p.wall, p.mean, p.lo, p.hi, p.runs}
  end
  series_s[#series_s + 1], series_w[#series_w + 1] = s, w
  -- First evaluation at or above each threshold (of the group's mean curve).
  local cross = {name}
  for _, th in ipairs(thresholds) do
    local hit
    for _, p in ipairs(agg) do
      if p.mean >= th - 1e-9 then hit = p; break end
    end
    cross[#cross + 1] = hit and math.floor(hit.step + 0.5) or ""
    cross[#cross + 1] = hit and string.format("%.1f", hit.wall) or ""
  end
  cross[#cross + 1] = agg[#agg].mean
  cross.speed = ns > 0 and sps / ns or nil
  cross.update = ns > 0 and upd / ns or nil
  cross.runs = #runs
  cross.last_step = math.floor(agg[#agg].step + 0.5)
  trows[#trows + 1] = cross
  print(string.format("%-16s %d runs, %d points, last %.3f [%.3f, %.3f] at %d env steps, %.1f min",
                      name, #runs, #agg, agg[#agg].mean, agg[#agg].lo, agg[#agg].hi,
                      math.floor(agg[#agg].step), agg[#agg].wall))
end
local dir = o.out:match("^(.*)/[^/]*$")
if dir then os.execute("mkdir -p '" .. dir .. "'") end
plot.write_csv(o.out .. ".csv", {"group", "env_step", "wall_min", "mean", "ci_lo", "ci_hi", "runs"}, rows)
local theader = {"group"}
for _, th in ipairs(thresholds) do
  theader[#theader + 1] = string.format("steps_to_%g", th)
  theader[#theader + 1] = string.format("minutes_to_%g", th)
end
theader[#theader + 1] = "last"
plot.write_csv(o.out .. "_thresholds.csv", theader, trows)
print(table.concat(theader, "  "))
for _, r in ipairs(trows) do
  local cells = {}
  for k, v in ipairs(r) do
    cells[k] = math.type(v) == "integer" and tostring(v) or type(v) == "number" and string.format("%.3g", v)
               or tostring(v)
  end
  print(table.concat(cells, "  "))
end
plot.lines{path = o.out .. ".svg", title = o.title, xlabel = "env steps", ylabel = "success rate",
           ymin = 0, ymax = 1, series = series_s}
plot.lines{path = o.out .. "_wall.svg", title = o.title, xlabel = "wall-clock (minutes)",
           ylabel = "success rate", ymin = 0, ymax = 1, series = series_w}
if o.markdown then
  local head = {"| run | runs |"}
  local rule = {"|---|---|"}
  for _, th in ipairs(thresholds) do
    head[#head + 1] = string.format(" env steps (min) to %g%% |", 100 * th)
    rule[#rule + 1] = "---|"
  end
  head[#head + 1] = " last point | env steps/s | update s per env step |"
  rule[#rule + 1] = "---|---|---|"
  print(table.concat(head) .. "\n" .. table.concat(rule))
  for _, r in ipairs(trows) do
    local cells = {"| " .. r[1] .. " | " .. r.runs .. " |"}
    for k = 1, #thresholds do
      local st, mn = r[2 * k], r[2 * k + 1]
      cells[#cells + 1] = st == "" and " - |" or string.format(" %s (%s) |", st, mn)
    end
    cells[#cells + 1] = string.format(" %.2f at %d | %s | %s |", r[#thresholds * 2 + 2], r.last_step,
                                      r.speed and string.format("%.1f", r.speed) or "-",
                                      r.update and string.format("%.3f", r.update) or "-")
    print(table.concat(cells))
  end
end
print("curves: " .. o.out .. ".svg, " .. o.out .. "_wall.svg, " .. o.out .. ".csv")
