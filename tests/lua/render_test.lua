-- timeout: 120
-- iwm.render from Lua: cameras from scenes/cameras.lua, scenes, images, writers, errors.
local T = require("iwm.test")
local R = iwm.render

local function plane_scene(z)
  local s = R.scene()
  s:add(R.plane{size = {20, 20}}, {0, 0, z}, "plane")
  return s
end

T.case("camera from the scene file: D435 intrinsics at 96x96", function()
  local cam = R.camera{}
  local k = cam:intrinsics()
  T.eq(k.width, 96)
  T.eq(k.height, 96)
  T.near(k.fx, 48 / math.tan(math.rad(29)), 1e-9)
  T.near(k.hfov_deg, 58, 1e-9)
  T.eq(cam:info().mount, "default")
  T.eq(cam:info().invalid_depth, 0.0)
  local small = R.camera{mount = "alt", width = 64, height = 48}
  T.eq(small:width(), 64)
  T.eq(small:height(), 48)
  T.eq(R.mounts(), {"alt", "default"})
  local ext = R.camera{mount = "external"}
  T.eq(ext:width(), 320)
end)

T.case("plane depth and edge pixel from Lua", function()
  local cam = R.camera{mount = {position = {0, 0, 0}, look_at = {0, 0, 1}, up = {0, -1, 0}}}
  local img = cam:render(plane_scene(0.4))
  local st = img:stats()
  T.eq(st.valid, 96 * 96)
  T.near(st.min, 0.4, 1e-5)
  T.near(st.max, 0.4, 1e-5)
  T.eq(#img, 96 * 96)
  T.eq(#img:bytes(), 4 * 96 * 96)
  -- A box whose left edge projects to u = 40.3: column 41 (1-based) is in, column 40 out.
  local k = cam:intrinsics()
  local z = 0.3
  local xe = (40.3 - k.cx) * z / k.fx
  local s = R.scene()
  s:add(R.box{size = {1, 1, 0.1}}, {xe + 0.5, 0, z + 0.05}, "box")
  local b = cam:render(s)
  T.eq(b:at(48, 40), 0.0)
  T.near(b:at(48, 41), z, 1e-5)
  local u, v, d = cam:project({xe, 0, z})
  T.near(u, 40.3, 1e-9)
  T.near(d, z, 0)
end)

T.case("mounts see the demo insertion scene, noise is seeded", function()
  local scene, hand = R.demo_scene{detail = 1}
  T.eq(#scene, 6)
  T.ok(scene:triangles() > 1000 and scene:triangles() < 10000, scene:triangles())
  for _, mount in ipairs({"default", "alt"}) do
    local img = R.camera{mount = mount}:render(scene, hand)
    local st = img:stats()
    T.ok(st.valid > 96 * 96 * 0.9, mount .. " sees mostly valid depth")
    T.ok(st.min > 0.03 and st.max < 1.0, mount)
  end
  local a = R.camera{noise = true, seed = 5}
  local b = R.camera{noise = true, seed = 5}
  local c = R.camera{noise = {sigma_rel = 0.01}, seed = 6}
  local ia, ib, ic = a:render(scene, hand), b:render(scene, hand), c:render(scene, hand)
  T.ok(ia:bytes() == ib:bytes(), "same seed, same bytes")
  T.ok(ia:bytes() ~= ic:bytes(), "other seed, other bytes")
  T.ok(a:render(scene, hand):bytes() ~= ia:bytes(), "the noise stream advances per frame")
  a:seed(5)
  T.ok(a:render(scene, hand):bytes() == ia:bytes(), "reseeding restarts the stream")
end)

T.case("pngs, grid and video", function()
  local dir = T.tmpdir()
  local scene, hand = R.demo_scene{detail = 1}
  local cam = R.camera{}
  local img = cam:render(scene, hand)
  R.save_depth_png(img, dir .. "/d.png")
  local back = R.load_depth_png(dir .. "/d.png")
  local worst = 0
  for r = 1, 96, 5 do
    for c = 1, 96, 5 do worst = math.max(worst, math.abs(back:at(r, c) - img:at(r, c))) end
  end
  T.ok(worst <= 0.5e-4 + 1e-7, "0.1 mm round trip, got " .. worst)
  R.save_color_png(img, dir .. "/c.png", {min = 0.05, max = 0.3, scale = 2})
  R.save_color_png(img, dir .. "/s.png", {shade = true, camera = cam})
  R.save_grid{images = {img, img, img}, labels = {"a", "b", "c"}, cols = 2, path = dir .. "/g.png",
              camera = cam, title = "grid"}
  local ext = R.camera{mount = "external"}
  local rec = R.recorder{path = dir .. "/e.avi", fps = 30, external_camera = ext, min = 0.05, max = 0.3}
  for i = 1, 5 do
    scene:set_pose(3, {0, 0, 0.05 - 0.002 * i})
    rec:add(cam:render(scene, hand), ext:render(scene))
  end
  T.eq(rec:frames(), 5)
  T.eq(rec:close(), 5)
  for _, f in ipairs({"d.png", "c.png", "s.png", "g.png", "e.avi"}) do
    local h = io.open(dir .. "/" .. f, "rb")
    T.ok(h, f .. " written")
    T.ok(#h:read("a") > 100, f .. " not empty")
    h:close()
  end
end)

T.case("bad input gives named errors", function()
  T.fails(function() R.camera{mount = "side"} end, "unknown mount 'side'")
  T.fails(function() R.camera{width = 0} end, "width and height must be in 1..4096")
  T.fails(function() R.camera{near_m = 2, far_m = 1} end, "0 < near < far")
  T.fails(function() R.camera{noise = {sigma = 1}} end, "unknown option 'sigma'")
  T.fails(function() R.camera{noise = {edge_dropout = 2}} end, "noise.edge_dropout")
  T.fails(function() R.camera{mount = 3} end, "mount")
  T.fails(function() R.camera{scene_file = "/nonexistent.lua"} end, "cannot load the camera scene file")
  T.fails(function() R.camera{mount = {position = {0, 0, 0}}} end, "exactly one of 'look_at'")
  local cam = R.camera{}
  T.fails(function() cam:render(42) end, "must be an iwm.render.Scene")
  T.fails(function() cam:render(R.scene(), {1, 2}) end, "pose must have 3")
  T.fails(function() R.scene():add({vertices = {{0, 0, 0}}, faces = {{1, 2, 3}}}) end,
          "is not a vertex")
  T.fails(function() R.scene():set_pose(1, {0, 0, 0}) end, "object index out of range")
  T.fails(function() R.load_depth_png("/nonexistent.png") end, "nonexistent.png")
  T.fails(function() R.image(96, 96):at(0, 1) end, "outside the 96x96 image")
  T.fails(function() R.save_color_png(R.image(4, 4), "/tmp/x.png", {shade = true}) end,
          "needs camera")
  cam:close()
  T.fails(function() cam:render(R.scene()) end, "Camera was closed")
  -- Any object with a render_camera method renders itself (the sim env's hook).
  local fake = {render_camera = function(self, c, extra) return "rendered", extra end}
  local other = R.camera{}
  local r1, r2 = other:render(fake, 7)
  T.eq(r1, "rendered")
  T.eq(r2, 7)
end)

T.case("contact sheet script (demo set) and assets meshes", function()
  local dir = T.tmpdir()
  local saved = arg
  arg = {"--set", "demo", "--out", dir .. "/cs.png", "--cols", "3", "--cell", "64"}
  dofile(iwm.root .. "/scripts/contact_sheet.lua")
  arg = saved
  local h = io.open(dir .. "/cs.png", "rb")
  T.ok(h, "contact sheet written")
  h:close()
  if iwm.assets and iwm.assets.mesh then
    local m = iwm.assets.mesh{vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
                              faces = {{1, 3, 2}, {1, 2, 4}, {2, 3, 4}, {1, 4, 3}}}
    local s = R.scene()
    s:add(m, {0, 0, 0}, "tet")
    T.eq(s:triangles(), 4)
  end
end)

T.case("decimated AutoMate socket renders like the original", function()
  local shared = T.shared_dir()
  if not shared or not iwm.assets then T.skip("needs ../shared/assets/automate and iwm.assets") end
  local a = iwm.assets.load_automate(shared .. "/assets/automate", {"00004"})[1]
  local socket = a:socket()
  local full = R.mesh(socket, {max_triangles = 0})
  local light = R.mesh(socket, {max_triangles = 3000})
  T.ok(full:triangles() > 10000, "the socket is heavy: " .. full:triangles())
  T.ok(light:triangles() <= 3000 and light:triangles() > 1000, "decimated: " .. light:triangles())
  local info = socket:info()
  local c = {}
  for j = 1, 3 do c[j] = 0.5 * (info.bbox_lo[j] + info.bbox_hi[j]) end
  local cam = R.camera{mount = {position = {c[1] + 0.06, c[2] - 0.06, c[3] + 0.08}, look_at = c,
                                up = {0, 0, 1}}, far_m = 2}
  local sa, sb = R.scene(), R.scene()
  sa:add(full, {0, 0, 0}, "full")
  sb:add(light, {0, 0, 0}, "light")
  local ia, ib = cam:render(sa), cam:render(sb)
  local both, err, differ = 0, 0, 0
  for r = 1, 96 do
    for col = 1, 96 do
      local x, y = ia:at(r, col), ib:at(r, col)
      if (x == 0) ~= (y == 0) then differ = differ + 1 end
      if x ~= 0 and y ~= 0 then both = both + 1; err = err + math.abs(x - y) end
    end
  end
  T.ok(both > 1000, "socket covers the image: " .. both)
  T.ok(err / both < 0.001, "mean depth error under 1 mm: " .. err / both)
  T.ok(differ < both / 10, "silhouettes agree: " .. differ .. " of " .. both)
end)

-- Issue 18.2: a pool with a camera plus agent:act segfaulted at process exit in the GL
-- context clean-up (5 of 5 runs), also after a Lua error. Each run is its own process,
-- under timeout(1): a render on the main thread before the pool existed made the exit hang
-- (the pool was gone before the contexts' release ran), which must fail, not block.
T.case("a process that rendered and planned exits cleanly, also after an error or os.exit", function()
  if not (iwm.sim and iwm.agent) then T.skip("built without sim or agent") end
  local script = T.tmpdir() .. "/gl_exit.lua"
  iwm.write_file(script, [[
local train = require("iwm.train")
if arg[1] == "main_first" then
  local s = iwm.render.scene()
  s:add(iwm.render.plane{size = {2, 2}}, {0, 0, 0.4}, "plane")
  assert(iwm.render.camera{mount = {position = {0, 0, 0}, look_at = {0, 0, 1}, up = {0, -1, 0}}}
         :render(s):stats().valid > 0)
end
local pool, layout = train.pool{assemblies = {iwm.sim.round_peg{}}, envs_per_assembly = 2,
                                camera = "default", image_size = 48}
local a = iwm.agent.new{preset = "1M", image_size = 48, prop_dim = 24, seed_steps = 0,
                        num_samples = 16, num_elites = 4, num_pi_trajs = 2, iterations = 1}
local prop = pool:reset()
for _ = 1, 2 do prop = pool:step(a:act(train.observe(pool, layout, prop))) end
if arg[1] == "error" then error("planned failure") end
if arg[1] == "exit" then os.exit(0) end
]])
  for _, mode in ipairs({"ok", "ok", "ok", "exit", "error", "error", "main_first", "main_first"}) do
    local f = io.popen(string.format("timeout -s KILL 30 '%s' '%s' %s 2>&1", arg[-1], script, mode))
    local out = f:read("a")
    local _, how, code = f:close()
    T.eq(how, "exit", mode .. ": the shell ended by a signal: " .. out)
    T.ok(code ~= 137, mode .. ": hung at exit (killed after 30 s): " .. out)
    T.ok(code < 128, mode .. ": ended by signal " .. (code - 128) .. ": " .. out)
    T.eq(code, mode == "error" and 1 or 0, mode .. ": " .. out)
  end
end)

T.run()
