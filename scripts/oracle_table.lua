-- The scripted oracle (lua/iwm/oracle.lua: knows the true socket pose) on every AutoMate
-- assembly from the hardest reset, N seeded trials each (one pool of N envs per assembly).
--   build/iwm scripts/oracle_table.lua [--dir D] [--work W] [--out O] [--trials 20]
--                                      [--seed 2024] [--ids 00004,00007] [--report]
--                                      [--reverse] [--descend 0.006] [--align fingertip]
-- --descend (the oracle's push per step, m) and --align (fingertip | plug) override the
-- oracle's defaults (lua/iwm/oracle.lua), for diagnosing failures; the table in docs/sim.md
-- is made with the defaults.
-- Resumable: each assembly's result is written atomically to <work>/<id>.json as soon as it is
-- done, and assemblies with a result file are skipped, so a killed run continues where it
-- stopped; a second process with --reverse on the same work directory shares the work from
-- the other end (each marks the assembly it runs). After every assembly the table of all results so far is rewritten:
-- <out>/sim_oracle_table.{csv,json,svg}; at the end (or with --report, which runs nothing)
-- the per-assembly table between the oracle-table markers of docs/sim.md is replaced.
-- Defaults: dir $IWM_SHARED_DIR/assets/automate (../shared), work build/oracle_table,
-- out docs/figures.
local oracle = require("iwm.oracle")
local plot = require("iwm.plot")

local opts = {trials = 20, seed = 2024, work = "build/oracle_table", out = "docs/figures",
              doc = "docs/sim.md"}
do
  local i = 1
  while i <= #arg do
    local k = arg[i]
    if k == "--report" then opts.report = true; i = i + 1
    elseif k == "--reverse" then opts.reverse = true; i = i + 1
    else
      local key = k:match("^%-%-(%w+)$")
      if not key or arg[i + 1] == nil or
         not ({dir = 1, work = 1, out = 1, trials = 1, seed = 1, ids = 1, doc = 1,
               descend = 1, align = 1})[key] then
        error("oracle_table: bad argument '" .. tostring(k) ..
              "' (expected --dir, --work, --out, --doc, --trials, --seed, --ids, --descend, --align, " ..
              "--reverse or --report)")
      end
      opts[key] = arg[i + 1]
      i = i + 2
    end
  end
  opts.trials, opts.seed = math.tointeger(tonumber(opts.trials)), math.tointeger(tonumber(opts.seed))
  assert(opts.trials and opts.trials >= 1, "oracle_table: --trials must be a positive integer")
  assert(opts.seed, "oracle_table: --seed must be an integer")
  if opts.descend or opts.align then
    opts.oracle = {descend = opts.descend and assert(tonumber(opts.descend),
                                                     "oracle_table: --descend must be a number (m)"),
                   align = opts.align}
  end
  if not opts.dir then
    opts.dir = (os.getenv("IWM_SHARED_DIR") or "../shared") .. "/assets/automate"
  end
end

local function exists(path)
  local f = io.open(path, "r")
  if f then f:close() return true end
  return false
end

local function all_ids()
  local grasps = iwm.json.read(opts.dir .. "/plug_grasps.json")
  local ids = {}
  for key in pairs(grasps) do ids[#ids + 1] = key:match("^asset_(.+)$") or key end
  table.sort(ids)
  return ids
end

local function loadavg()
  local f = io.open("/proc/loadavg", "r")
  if not f then return "" end
  local s = f:read("l") or ""
  f:close()
  return s:match("^(%S+ %S+ %S+)") or s
end

local function dist2(a, b) return math.sqrt((a[1] - b[1]) ^ 2 + (a[2] - b[2]) ^ 2) end
local function dist3(a, b)
  return math.sqrt((a[1] - b[1]) ^ 2 + (a[2] - b[2]) ^ 2 + (a[3] - b[3]) ^ 2)
end

-- Plug position in the fingertip frame (to see a grasp slip): R(q)^T (p_plug - p_tip).
local function in_frame(pose, p)
  local x, y, z, w = -pose.q[1], -pose.q[2], -pose.q[3], pose.q[4]   -- conjugate
  local v = {p[1] - pose.p[1], p[2] - pose.p[2], p[3] - pose.p[3]}
  -- rotate v by (x, y, z, w): v + 2 w (u x v) + 2 u x (u x v)
  local cx, cy, cz = y * v[3] - z * v[2], z * v[1] - x * v[3], x * v[2] - y * v[1]
  local dx, dy, dz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
  return {v[1] + 2 * (w * cx + dx), v[2] + 2 * (w * cy + dy), v[3] + 2 * (w * cz + dz)}
end

-- Why a trial failed, from its record (nil when it succeeded).
local function failure_reason(t)
  if t.success then return nil end
  if t.reason ~= "time_limit" then return t.reason end
  if t.slip_mm > 5 then return "grasp slip" end
  if t.final_lateral_mm > 1.5 and t.final_height_mm > t.dd_mm - 2 then
    return "not aligned"
  end
  if t.final_height_mm > t.dd_mm then return "jammed at entry" end
  return "stuck part way"
end

local function run_assembly(id)
  local t0 = iwm.clock()
  local a = iwm.assets.load_automate(opts.dir, {id})[1]
  local s = iwm.sim.assembly(a)                 -- builds or loads the SDFs (cached)
  local t_sdf = iwm.clock() - t0
  local n = opts.trials
  local list = {}
  for i = 1, n do list[i] = s end
  local pool = iwm.sim.pool{assemblies = list, seed = opts.seed}
  for i = 1, n do
    local r = pool:env(i):reset_spec()
    assert(math.abs(r.disp_min - r.hardest) < 1e-12, "oracle_table: reset is not the hardest")
  end
  pool:reset()
  local steps = iwm.sim.scene():get().timing.episode_steps
  local trials, slip0 = {}, {}
  for i = 1, n do
    local st = pool:env(i):state()
    slip0[i] = in_frame(st.fingertip, st.plug.p)
    trials[i] = {trial = i, success = false, reason = "", min_height_mm = 1e9, final_height_mm = 1e9,
                 max_penetration_mm = 0, slip_mm = 0, initial_disp_mm = st.initial_disp * 1e3,
                 dd_mm = st.disassembly_dist * 1e3}
  end
  -- The run stops early once every trial has succeeded (a success is final: success_any) and
  -- sits within 2 mm of fully inserted; otherwise it runs the full episode, so every failure
  -- is seen to its end.
  local ended, steps_run = {}, 0
  for step = 1, steps do
    local all_in = true
    for i = 1, n do
      local t = trials[i]
      all_in = all_in and t.success and t.final_height_mm < 2
    end
    if all_in then break end
    steps_run = step
    local states = {}
    for i = 1, n do states[i] = pool:env(i):state() end
    local _, terms = pool:step(oracle.actions(pool, opts.oracle and {descend = opts.oracle.descend,
                                                                  align = opts.oracle.align}))
    for i = 1, n do
      if not ended[i] then
        local t, st = trials[i], states[i]
        if terms.success_any[i] and not t.success then
          t.success, t.success_step = true, step
        end
        t.max_penetration_mm = math.max(t.max_penetration_mm, terms.max_penetration[i] * 1e3)
        t.final_height_mm = terms.height[i] * 1e3
        t.min_height_mm = math.min(t.min_height_mm, t.final_height_mm)
        t.final_keypoint_mm = terms.keypoint_dist[i] * 1e3
        -- lateral error from the state before the step (the state after an auto-reset is
        -- a new episode's)
        t.final_lateral_mm = dist2(st.plug.p, st.goal_plug.p) * 1e3
        t.slip_mm = math.max(t.slip_mm, dist3(in_frame(st.fingertip, st.plug.p), slip0[i]) * 1e3)
        if terms.done[i] then
          ended[i] = true
          t.reason = terms.reason[i]
        end
      end
    end
  end
  local ok, inserted, reasons = 0, 0, {}
  for i = 1, n do
    local t = trials[i]
    if t.reason == "" then t.reason = steps_run < steps and "stopped: all inserted" or "not ended" end
    t.failure = failure_reason(t)
    if t.success then ok = ok + 1 end
    if t.final_height_mm < 2 then inserted = inserted + 1 end
    if t.failure then reasons[t.failure] = (reasons[t.failure] or 0) + 1 end
  end
  local rs, first = {}, {}
  for i = 1, n do if trials[i].success_step then first[#first + 1] = trials[i].success_step end end
  table.sort(first)
  for k, v in pairs(reasons) do rs[#rs + 1] = string.format("%s x%d", k, v) end
  table.sort(rs)
  local info = a:info()
  return {id = id, trials = n, success = ok, inserted_2mm = inserted,
          failures = table.concat(rs, "; "), clearance_mm = info.clearance_m * 1e3,
          disassembly_mm = trials[1].dd_mm, divergences = (function()
            local d = 0
            for _, v in ipairs(pool:divergences()) do d = d + v end
            return d end)(),
          steps_run = steps_run, median_success_step = first[(#first + 1) // 2] or -1,
          sdf_seconds = t_sdf, seconds = iwm.clock() - t0, load = loadavg(), seed = opts.seed,
          date = os.date("!%Y-%m-%d %H:%M UTC"), per_trial = trials}
end

local function collect(ids)
  local rows = {}
  for _, id in ipairs(ids) do
    local p = opts.work .. "/" .. id .. ".json"
    if exists(p) then rows[#rows + 1] = iwm.json.read(p) end
  end
  return rows
end

local function write_summary(rows, total)
  os.execute("mkdir -p '" .. opts.out .. "'")
  local header = {"id", "trials", "success", "inserted_2mm", "clearance_mm", "disassembly_mm",
                  "divergences", "failures", "seconds", "load"}
  local csv, json = {}, {}
  local labels, values = {}, {}
  local good = 0
  for _, r in ipairs(rows) do
    csv[#csv + 1] = {r.id, r.trials, r.success, r.inserted_2mm, string.format("%.3f", r.clearance_mm),
                     string.format("%.2f", r.disassembly_mm), r.divergences, r.failures,
                     string.format("%.1f", r.seconds), r.load}
    local j = {}
    for k, v in pairs(r) do if k ~= "per_trial" then j[k] = v end end
    json[#json + 1] = j
    labels[#labels + 1], values[#values + 1] = r.id, 100 * r.success / r.trials
    if r.success >= 0.9 * r.trials then good = good + 1 end
  end
  plot.write_csv(opts.out .. "/sim_oracle_table.csv", header, csv)
  iwm.json.write(opts.out .. "/sim_oracle_table.json",
                 {trials = opts.trials, seed = opts.seed, done = #rows, total = total,
                  at_least_90 = good, assemblies = json}, 1)
  if #rows > 0 then
    plot.bars{path = opts.out .. "/sim_oracle_table.svg", labels = labels, values = values,
              ymin = 0, ymax = 100, width = 1200, height = 360,
              title = string.format("oracle success per AutoMate assembly (%d trials, hardest reset): %d of %d >= 90%%",
                                    opts.trials, good, #rows),
              ylabel = "success %", xlabel = "assemblies, sorted by id"}
  end
  return good
end

local function write_doc(rows, total, good)
  if not exists(opts.doc) then return end
  local lines = {"<!-- oracle-table:begin (written by scripts/oracle_table.lua) -->", "",
                 string.format("%d of %d assemblies done; **%d of %d reach >= 90%%** (%d trials each, " ..
                               "hardest reset, seed %d).", #rows, total, good, #rows, opts.trials, opts.seed),
                 "",
                 "| id | clearance mm | disassembly mm | success | within 2 mm | failures (reason x trials) | s | load |",
                 "|---|---|---|---|---|---|---|---|"}
  for _, r in ipairs(rows) do
    lines[#lines + 1] = string.format("| %s | %.3f | %.1f | %d/%d | %d | %s | %.0f | %s |", r.id,
                                      r.clearance_mm, r.disassembly_mm, r.success, r.trials,
                                      r.inserted_2mm, r.failures ~= "" and r.failures or "-",
                                      r.seconds, r.load)
  end
  lines[#lines + 1] = ""
  lines[#lines + 1] = "<!-- oracle-table:end -->"
  local text = iwm.read_file(opts.doc)
  local b = text:find("<!-- oracle-table:begin", 1, true)
  local e = text:find("<!-- oracle-table:end -->", 1, true)
  local block = table.concat(lines, "\n")
  if b and e then
    text = text:sub(1, b - 1) .. block .. text:sub(e + #"<!-- oracle-table:end -->")
  else
    text = text .. "\n" .. block .. "\n"
  end
  iwm.write_file(opts.doc, text)
end

local ids = opts.ids and (function()
  local t = {}
  for id in opts.ids:gmatch("[^,]+") do t[#t + 1] = id end
  return t end)() or all_ids()
os.execute("mkdir -p '" .. opts.work .. "'")

-- Another worker (a second process on the same work directory, e.g. with --reverse) marks
-- the assembly it runs with <id>.running holding its pid; a marker whose process is gone is
-- stale (a killed run) and ignored.
local function my_pid()
  local f = io.open("/proc/self/stat", "r")
  local pid = f and f:read("n")
  if f then f:close() end
  return pid
end
local pid = my_pid()
local function taken(id)
  if exists(opts.work .. "/" .. id .. ".json") then return true end
  local f = io.open(opts.work .. "/" .. id .. ".running", "r")
  if not f then return false end
  local other = f:read("n")
  f:close()
  return other ~= nil and other ~= pid and exists("/proc/" .. other .. "/stat")
end

if not opts.report then
  local todo = {}
  for _, id in ipairs(ids) do
    if not taken(id) then todo[#todo + 1] = id end
  end
  if opts.reverse then
    local r = {}
    for k = #todo, 1, -1 do r[#r + 1] = todo[k] end
    todo = r
  end
  print(string.format("oracle_table: %d assemblies, %d done or taken, %d to run (%d trials each, seed %d)",
                      #ids, #ids - #todo, #todo, opts.trials, opts.seed))
  local prog = iwm.progress{total = #todo, label = "oracle table"}
  for k, id in ipairs(todo) do
    if not taken(id) then
      iwm.write_file(opts.work .. "/" .. id .. ".running", tostring(pid))
      local ok, r = pcall(run_assembly, id)
      if not ok then
        r = {id = id, trials = opts.trials, success = 0, inserted_2mm = 0, clearance_mm = 0,
             disassembly_mm = 0, divergences = 0, failures = "error: " .. tostring(r):gsub("\n", " "),
             seconds = 0, load = loadavg(), seed = opts.seed, date = os.date("!%Y-%m-%d %H:%M UTC")}
      end
      iwm.json.write(opts.work .. "/" .. id .. ".json", r, 1)
      io.stderr:write(string.format("%s: %d/%d success, %d within 2 mm%s (%.0f s)\n", id, r.success,
                                    r.trials, r.inserted_2mm,
                                    r.failures ~= "" and (", " .. r.failures) or "", r.seconds))
      os.remove(opts.work .. "/" .. id .. ".running")
      write_summary(collect(ids), #ids)
    end
    prog:update(k, id)
  end
  prog:finish()
end
local rows = collect(ids)
local good = write_summary(rows, #ids)
write_doc(rows, #ids, good)
print(string.format("oracle_table: %d of %d assemblies done, %d with >= 90%% success", #rows, #ids, good))
