-- SDF accuracy, build time and memory of every AutoMate socket (the full check that ctest's
-- Sdf.AutomateSocketsMatchExactDistance runs on three of them).
--   build/iwm scripts/sdf_accuracy.lua [out_dir] [automate_dir] [ids...]
-- (ids may also be a range "first:last" of positions in the sorted list, to split the work
-- over several processes; each writes sdf_accuracy[_first_last].csv.)
-- Per socket: the SDF is built on one core (threads=1) with the voxel from the assembly's
-- measured clearance (as assembly:build_sdfs does), then compared with exact point-to-mesh
-- distances on seeded random points within 2 mm of the surface and points concentrated around
-- sharp edges and corners (sdf:check). Writes <out_dir>/sdf_accuracy.csv (one row per socket)
-- and sdf_accuracy.json (summary); out_dir defaults to docs/figures. Exits non-zero when a
-- socket misses the targets (|error| <= 0.02 mm, no far sign error, <= 32 MB).
--   build/iwm scripts/sdf_accuracy.lua merge out_dir part1.csv part2.csv ...
-- merges the tables of split runs into out_dir/sdf_accuracy.csv (sorted by id) with its summary
-- and the plots sdf_accuracy_error.svg (max error per socket against the 0.02 mm target) and
-- sdf_accuracy_build.svg (build time per socket against the 10 s goal). A full run (no range)
-- writes the plots too.
local plot = require("iwm.plot")
local HEADER = "id,faces,clearance_mm,voxel_mm,build_s_one_core,memory_mb,fine_blocks,exact_cells,points,edge_points," ..
               "max_error_mm,p99_error_mm,wrong_sign_far,max_gradient_error"

local function q(t, x) return t[math.max(1, math.ceil(x * #t))] end

-- rows: CSV lines without the header. Writes the table, its summary and the plots.
local function finish(out_dir, rows, name)
  table.sort(rows)
  iwm.write_file(out_dir .. "/" .. name .. ".csv", HEADER .. "\n" .. table.concat(rows, "\n") .. "\n")
  local ids, errs, builds, mems, failures = {}, {}, {}, {}, {}
  local worst, worst_id, fast, within = 0, nil, 0, 0
  for _, line in ipairs(rows) do
    local c = {}
    for v in line:gmatch("[^,]+") do c[#c + 1] = v end
    local e, b, m, far = tonumber(c[11]), tonumber(c[5]), tonumber(c[6]), tonumber(c[13])
    ids[#ids + 1], errs[#errs + 1], builds[#builds + 1], mems[#mems + 1] = c[1], e, b, m
    if e > worst then worst, worst_id = e, c[1] end
    if b <= 10 then fast = fast + 1 end
    if e <= 0.02 then within = within + 1 end
    if e > 0.02 or far > 0 or m > 32 then failures[#failures + 1] = c[1] end
  end
  plot.bars{path = out_dir .. "/" .. name .. "_error.svg", labels = ids, values = errs, ymin = 0,
            ymax = math.max(0.025, worst * 1.05),
            title = string.format("SDF max |error| within 2 mm per AutoMate socket (%d sockets, target 0.02 mm)", #ids),
            ylabel = "max |error| (mm)", xlabel = "socket (sorted by id)"}
  plot.bars{path = out_dir .. "/" .. name .. "_build.svg", labels = ids, values = builds, ymin = 0,
            title = string.format("SDF build time per AutoMate socket, one core (%d of %d <= 10 s)", fast, #ids),
            ylabel = "CPU seconds", xlabel = "socket (sorted by id)", color = "#ff7f0e"}
  local sb, sm, se = {}, {}, {}
  for i = 1, #builds do sb[i], sm[i], se[i] = builds[i], mems[i], errs[i] end
  table.sort(sb); table.sort(sm); table.sort(se)
  local summary = {sockets = #ids, worst_id = worst_id, worst_max_error_mm = worst, max_error_mm_median = q(se, 0.5),
                   within_target = within, build_s_median = q(sb, 0.5), build_s_max = sb[#sb], build_within_10s = fast,
                   memory_mb_median = q(sm, 0.5), memory_mb_max = sm[#sm], failures = failures}
  iwm.write_file(out_dir .. "/" .. name .. ".json", iwm.json.encode(summary, 2) .. "\n")
  print(string.format("sdf_accuracy: %d sockets, worst max error %.4f mm (%s), %d within 0.02 mm, build %.1f s median / " ..
    "%.1f s max (%d <= 10 s), memory %.1f MB median / %.1f MB max, %d failing", #ids, worst, tostring(worst_id), within,
    q(sb, 0.5), sb[#sb], fast, q(sm, 0.5), sm[#sm], #failures))
  if #failures > 0 then print("failing: " .. table.concat(failures, " ")) end
  return #failures
end

if arg[1] == "merge" then
  local out_dir = assert(arg[2], "sdf_accuracy merge: out_dir expected")
  local rows = {}
  for i = 3, #arg do
    local f = assert(io.open(arg[i]), "sdf_accuracy merge: cannot read " .. arg[i])
    local first = true
    for line in f:lines() do
      if first then
        assert(line == HEADER, "sdf_accuracy merge: " .. arg[i] .. " has another header")
        first = false
      elseif line ~= "" then
        rows[#rows + 1] = line
      end
    end
    f:close()
  end
  os.exit(finish(out_dir, rows, "sdf_accuracy") > 0 and 1 or 0)
end

local out_dir = arg[1] or "docs/figures"
local dir = arg[2]
if not dir or dir == "" then dir = (os.getenv("IWM_SHARED_DIR") or "../shared") .. "/assets/automate" end
local ids = {}
for i = 3, #arg do ids[#ids + 1] = arg[i] end
local suffix = ""
if #ids == 1 and ids[1]:find(":") then
  local first, last = ids[1]:match("^(%d+):(%d+)$")
  assert(first, "sdf_accuracy: a range is first:last (got " .. ids[1] .. ")")
  local all = iwm.assets.automate_ids(dir)
  ids = {}
  for i = tonumber(first), math.min(tonumber(last), #all) do ids[#ids + 1] = all[i] end
  suffix = "_" .. first .. "_" .. last
end
if #ids == 0 then ids = iwm.assets.automate_ids(dir) end
os.execute("mkdir -p '" .. out_dir .. "'")

local csv = {HEADER}
local p = iwm.progress{total = #ids, label = "sdf_accuracy"}
for k, id in ipairs(ids) do
  local a = iwm.assets.load_automate(dir, {id})[1]
  local info = a:info()
  local socket = a:socket()
  local gap = math.max(info.clearance_m, 0)
  if gap == 0 then gap = 0.0008 end  -- as assembly:build_sdfs (4 x min voxel): touching or overlapping -> 0.4 mm voxel
  local t0 = os.clock()
  local sdf = iwm.assets.sdf(socket, {gap = gap, threads = 1})
  local build_s = os.clock() - t0
  local si = sdf:info()
  local r = sdf:check(socket, {points = 20000, edge_points = 10000, seed = 7})
  local mb = si.memory_bytes / 1e6
  csv[#csv + 1] = string.format("%s,%d,%.4f,%.4f,%.2f,%.2f,%d,%d,%d,%d,%.5f,%.5f,%d,%.4f", id, socket:info().faces,
    info.clearance_m * 1e3, si.voxel * 1e3, build_s, mb, si.fine_blocks, si.exact_cells, r.points, r.edge_points,
    r.max_error * 1e3, r.p99_error * 1e3, r.wrong_sign_far, r.max_gradient_error)
  -- Rows so far, so a long run leaves its results even if stopped.
  local part = assert(io.open(out_dir .. "/sdf_accuracy" .. suffix .. ".partial.csv", "w"))
  part:write(table.concat(csv, "\n"), "\n")
  part:close()
  p:update(k)
end
os.remove(out_dir .. "/sdf_accuracy" .. suffix .. ".partial.csv")
p:finish()
local rows = {}
for i = 2, #csv do rows[#rows + 1] = csv[i] end
if finish(out_dir, rows, "sdf_accuracy" .. suffix) > 0 then os.exit(1) end
