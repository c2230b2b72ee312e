-- timeout: 240
-- iwm.assets from Lua: generator, loaders, meshes, SDF queries and named errors on bad input.
local T = require("iwm.test")
local A = iwm.assets

local function box_mesh(name, drop_face)
  local v = {}
  for i = 0, 7 do
    v[#v + 1] = {(i & 1) * 0.02, ((i >> 1) & 1) * 0.02, ((i >> 2) & 1) * 0.02}
  end
  local f = {{1, 3, 2}, {2, 3, 4}, {5, 6, 7}, {6, 8, 7}, {1, 2, 5}, {2, 6, 5},
             {3, 7, 4}, {4, 7, 8}, {1, 5, 3}, {3, 5, 7}, {2, 4, 6}, {4, 8, 6}}
  if drop_face then table.remove(f) end
  return A.mesh{vertices = v, faces = f, name = name}
end

T.case("generate writes a loadable set with five-digit ids", function()
  local dir = T.tmpdir() .. "/gen"
  local set = A.generate{seed = 4, count = 14, dir = dir}
  T.eq(#set, 14)
  local info = set[1]:info()
  T.eq(info.id, "00001")
  T.eq(info.source, "generated")
  T.ok(info.plug.watertight and info.socket.watertight)
  local back = A.load(dir)
  T.eq(#back, 14)
  T.eq(back[14]:info().id, "00014")
  T.near(back[3]:info().clearance_m, set[3]:info().clearance_m, 1e-12)
  local c, lift = back[3]:measure()
  T.near(c, set[3]:info().params.clearance_m, 1e-6)
  T.near(lift, set[3]:info().params.pocket_depth_m, 1e-9)
  local train, test = A.split({"00003", "00001", "00002", "00004"})
  T.eq(train, {"00001", "00002"})
  T.eq(test, {"00003", "00004"})
  T.ok(#A.families() >= 12)
end)

T.case("mesh validate, save and mass properties", function()
  local m = box_mesh("lua box")
  local r = m:validate()
  T.ok(r.ok and r.clean and r.watertight, r.summary)
  local open = box_mesh("open box", true):validate()
  T.ok(open.ok and not open.watertight)
  T.eq(open.warnings[1].code, "open_boundary")
  T.ok(open.warnings[1].message:find("open box"))
  local mp = m:mass_properties(8000)
  T.near(mp.mass, 8000 * 8e-6, 1e-12)
  T.near(mp.com[3], 0.01, 1e-12)
  local path = T.tmpdir() .. "/box.stl"
  m:save(path)
  local back = A.load_mesh(path)
  T.eq(back:info().faces, 12)
  T.eq(back:info().vertices, 8)
  local pts, nrm = m:sample(50, {seed = 2})
  T.eq(#pts, 50)
  T.near(nrm[1][1] ^ 2 + nrm[1][2] ^ 2 + nrm[1][3] ^ 2, 1, 1e-12)
end)

T.case("sdf query: values and gradients, flat or nested points", function()
  local s = A.sdf(box_mesh("sdf box"), {voxel = 0.0005})
  local v, g = s:query({{0.01, 0.01, 0.025}, {0.01, 0.01, 0.01}})
  T.near(v[1], 0.005, 1e-6)
  T.near(v[2], -0.01, 1e-6)
  T.near(g[1][3], 1, 2e-3)
  local fv, fg = s:query({0.01, 0.01, 0.025})
  T.near(fv[1], v[1], 0)
  T.eq(#fg, 3)
  T.ok(s:info().memory_bytes > 0)
end)

T.case("automate loader on two shared ids", function()
  local shared = T.shared_dir()
  if not shared then T.skip("../shared absent (IWM_SHARED_DIR)") end
  local dir = shared .. "/assets/automate"
  local set = A.load_automate(dir, {"00015", "00296"})
  T.eq(#set, 2)
  local i = set[1]:info()
  T.eq(i.id, "00015")
  T.near(i.disassembly_dist_m, 0.027, 1e-9)
  T.near(i.grasp.quat_wxyz[1], 0.0, 1e-6)
  T.near(i.clearance_m, 0.00048, 0.00003)
  T.eq(#A.automate_ids(dir), 90)
end)

T.case("bad input gives named errors", function()
  T.fails(function() A.generate{seed = 1, count = 0} end, "count must be")
  T.fails(function() A.generate{sed = 1} end, "unknown option 'sed'")
  T.fails(function() A.generate{families = {"hexagonn"}, count = 2} end, "hexagonn")
  T.fails(function() A.load_mesh("/nonexistent/x.obj") end, "not found")
  T.fails(function() A.load_mesh("/tmp/x.dae") end, "not found")
  T.fails(function() A.load("/nonexistent") end, "index.json")
  T.fails(function() A.load_automate("/nonexistent") end, "not a directory")
  T.fails(function() A.split({"123"}) end, "five digits")
  T.fails(function() A.mesh{vertices = {{0, 0, 0}}, faces = {{1, 2, 3}}} end, "out of range")
  T.fails(function() A.sdf(box_mesh("b"), {voxel = -1}) end, "voxel")
  T.fails(function() box_mesh("b"):mass_properties(-5) end, "density")
  local s = A.sdf(box_mesh("b2"), {voxel = 0.0005})
  T.fails(function() s:query({{1, 2}}) end, "3 numbers")
  T.fails(function() s:query({1, 2, 0 / 0}) end, "finite")
  T.fails(function() A.sdf("not a mesh") end, "Mesh")
  local set = A.generate{seed = 9, count = 1, dir = T.tmpdir() .. "/one"}
  T.fails(function() set[1]:socket_sdf() end, "not built")
end)

T.run()
