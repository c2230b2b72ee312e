-- Contact sheet of an assembly set: every assembly's socket with its plug lifted above it,
-- rendered as shaded depth from one fixed external viewpoint, in a grid labelled with ids.
--   iwm scripts/contact_sheet.lua [options]
--     --set generated|automate|demo   which set (default generated: iwm.assets.default_set();
--                                     automate: <shared>/assets/automate or --dir; demo:
--                                     render primitives, no assets layer needed)
--     --dir DIR        directory of the set (automate layout, or our format with --set generated)
--     --ids a,b,c      only these ids
--     --out PATH       PNG to write (default contact_sheet_<set>.png)
--     --cols N         grid columns (default 10)
--     --cell PX        cell width in pixels (default 160; images are 4:3)
--     --fit set|each   set: one camera for the whole set (a truly fixed viewpoint, framed on
--                      the largest assembly; relative sizes are comparable); each: the same
--                      direction, distance fitted to every assembly (default set)
--     --lift M         plug lift above its inserted pose (default: its disassembly distance + 5 mm)
--     --max_triangles N  decimate each mesh to N triangles first (default 0: full detail; the
--                      wrist camera's scenes use 3000, scenes/cameras.lua)
-- Prints one line per assembly and the PNG path.
local R = iwm.render

local function parse(argv)
  local o = {set = "generated", cols = 10, cell = 160, fit = "set", max_triangles = 0}
  local i = 1
  while i <= #argv do
    local k, v = argv[i], argv[i + 1]
    local key = k:match("^%-%-([%w_]+)$")
    if not key or v == nil then error("contact_sheet: bad argument '" .. tostring(k) .. "' (see the header for usage)", 0) end
    o[key] = v
    i = i + 2
  end
  for _, k in ipairs({"cols", "cell", "max_triangles"}) do
    o[k] = math.tointeger(tonumber(o[k])) or error("contact_sheet: --" .. k .. " must be an integer", 0)
  end
  if o.lift then o.lift = tonumber(o.lift) or error("contact_sheet: --lift must be a number", 0) end
  if o.fit ~= "set" and o.fit ~= "each" then error("contact_sheet: --fit must be set or each", 0) end
  if o.ids then
    local ids = {}
    for id in o.ids:gmatch("[^,]+") do ids[#ids + 1] = id end
    o.ids = ids
  end
  o.out = o.out or ("contact_sheet_" .. o.set .. ".png")
  return o
end

-- Items: {id=, socket=mesh, plug=mesh, lo={...}, hi={...} (assembled bbox), lift=}.
local function demo_items()
  local items = {}
  for k = 1, 6 do
    local r = 0.004 + 0.002 * k
    items[k] = {
      id = string.format("%05d", k),
      socket = R.block_with_hole{size = {4 * r, 4 * r, 3 * r}, hole_radius = 1.1 * r, hole_depth = 2 * r},
      plug = R.cylinder{radius = r, height = 4 * r},
      lo = {-2 * r, -2 * r, 0}, hi = {2 * r, 2 * r, 5 * r},
      plug_z = r, lift = 2 * r,
    }
  end
  return items
end

local function asset_items(o)
  local A = iwm.assets
  if not A then error("contact_sheet: this build has no iwm.assets module (use --set demo)", 0) end
  local list
  if o.set == "automate" then
    local dir = o.dir
    if not dir then
      local shared = os.getenv("IWM_SHARED_DIR") or (iwm.root .. "/../shared")
      dir = shared .. "/assets/automate"
    end
    list = A.load_automate(dir, o.ids)
  elseif o.set == "generated" then
    list = o.dir and A.load(o.dir, o.ids) or A.default_set(o.ids)
  else
    error("contact_sheet: --set must be generated, automate or demo (got " .. o.set .. ")", 0)
  end
  local items = {}
  for _, a in ipairs(list) do
    local info = a:info()
    local plug, socket = a:plug(), a:socket()
    local pi, si = plug:info(), socket:info()
    local lo, hi = {}, {}
    for j = 1, 3 do
      lo[j] = math.min(pi.bbox_lo[j], si.bbox_lo[j])
      hi[j] = math.max(pi.bbox_hi[j], si.bbox_hi[j])
    end
    items[#items + 1] = {id = info.id, socket = socket, plug = plug, lo = lo, hi = hi, plug_z = 0,
                         lift = (info.disassembly_dist_m or 0) + 0.005}
  end
  return items
end

-- The viewpoint: from the front-right, 35 degrees above the table, looking at the centre.
local dir = {0.62, -0.62, 0.48}
local function camera_for(centre, radius, width, height)
  local fov = 40
  local dist = radius / math.sin(math.rad(fov * 0.75) / 2) * 1.05
  local n = math.sqrt(dir[1] ^ 2 + dir[2] ^ 2 + dir[3] ^ 2)
  local eye = {}
  for j = 1, 3 do eye[j] = centre[j] + dir[j] / n * dist end
  return R.camera{mount = {position = eye, look_at = centre, up = {0, 0, 1}}, width = width,
                  height = height, hfov_deg = fov, vfov_deg = fov * 0.75,
                  near_m = math.max(1e-3, dist - 2 * radius), far_m = dist + 2 * radius}
end

local function bounds(item, lift)
  local lo, hi = item.lo, {item.hi[1], item.hi[2], item.hi[3] + lift}
  local c, r = {}, 0
  for j = 1, 3 do
    c[j] = 0.5 * (lo[j] + hi[j])
    r = r + (hi[j] - lo[j]) ^ 2
  end
  return c, 0.5 * math.sqrt(r)
end

local o = parse(arg)
local items = o.set == "demo" and demo_items() or asset_items(o)
if #items == 0 then error("contact_sheet: no assemblies found", 0) end
local width = o.cell
local height = math.floor(o.cell * 3 / 4)
local set_centre, set_radius = {0, 0, 0}, 0
for _, it in ipairs(items) do
  local c, r = bounds(it, o.lift or it.lift)
  if r > set_radius then set_radius, set_centre = r, c end
end
local shared_cam = camera_for(set_centre, set_radius, width, height)
local images, labels = {}, {}
local progress = iwm.progress{total = #items, label = "contact sheet"}
for k, it in ipairs(items) do
  local lift = o.lift or it.lift
  local scene = R.scene()
  local budget = {max_triangles = o.max_triangles}
  scene:add(R.mesh(it.socket, budget), {0, 0, 0}, "socket")
  scene:add(R.mesh(it.plug, budget), {0, 0, it.plug_z + lift}, "plug")
  local cam = shared_cam
  if o.fit == "each" then
    local c, r = bounds(it, lift)
    cam = camera_for(c, r, width, height)
  end
  local img = cam:render(scene)
  images[k], labels[k] = img, it.id
  print(string.format("%s  %5d triangles  %d pixels", it.id, scene:triangles(), img:stats().valid))
  progress:update(k)
end
progress:finish()
R.save_grid{images = images, labels = labels, cols = o.cols, cell = width, camera = shared_cam,
            title = string.format("%s set, %d assemblies (fit: %s)", o.set, #items, o.fit),
            path = o.out}
print(o.out)
