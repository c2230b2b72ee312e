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

local csv = {"id,faces,clearance_mm,voxel_mm,build_s_one_core,memory_mb,fine_blocks,exact_cells,points,edge_points," ..
             "max_error_mm,p99_error_mm,wrong_sign_far,max_gradient_error"}
local worst = {max_error = 0}
local failures, builds, mems = {}, {}, {}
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
  builds[#builds + 1], mems[#mems + 1] = build_s, mb
  csv[#csv + 1] = string.format("%s,%d,%.4f,%.4f,%.2f,%.2f,%d,%d,%d,%d,%.5f,%.5f,%d,%.4f", id, socket:info().faces,
    info.clearance_m * 1e3, si.voxel * 1e3, build_s, mb, si.fine_blocks, si.exact_cells, r.points, r.edge_points,
    r.max_error * 1e3, r.p99_error * 1e3, r.wrong_sign_far, r.max_gradient_error)
  if r.max_error > worst.max_error then worst = {id = id, max_error = r.max_error, point = r.worst_point} end
  if r.max_error > 2e-5 or r.wrong_sign_far > 0 or mb > 32 then failures[#failures + 1] = id end
  -- Rows so far, so a long run leaves its results even if stopped.
  local part = assert(io.open(out_dir .. "/sdf_accuracy" .. suffix .. ".partial.csv", "w"))
  part:write(table.concat(csv, "\n"), "\n")
  part:close()
  p:update(k)
end
os.remove(out_dir .. "/sdf_accuracy" .. suffix .. ".partial.csv")
p:finish()
local function write_atomic(path, text)
  local f = assert(io.open(path .. ".tmp", "w"))
  f:write(text)
  f:close()
  assert(os.rename(path .. ".tmp", path))
end
write_atomic(out_dir .. "/sdf_accuracy" .. suffix .. ".csv", table.concat(csv, "\n") .. "\n")
table.sort(builds)
table.sort(mems)
local function q(t, x) return t[math.max(1, math.ceil(x * #t))] end
local summary = {sockets = #ids, worst_id = worst.id, worst_max_error_mm = worst.max_error * 1e3,
                 build_s_median = q(builds, 0.5), build_s_max = builds[#builds],
                 memory_mb_median = q(mems, 0.5), memory_mb_max = mems[#mems], failures = failures}
write_atomic(out_dir .. "/sdf_accuracy" .. suffix .. ".json", iwm.json.encode(summary, 2) .. "\n")
print(string.format("sdf_accuracy: %d sockets, worst max error %.4f mm (%s), build %.1f s median / %.1f s max, " ..
  "memory %.1f MB median / %.1f MB max, %d failing", #ids, worst.max_error * 1e3, tostring(worst.id),
  q(builds, 0.5), builds[#builds], q(mems, 0.5), mems[#mems], #failures))
if #failures > 0 then
  print("failing: " .. table.concat(failures, " "))
  os.exit(1)
end
