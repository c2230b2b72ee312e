-- timeout: 120
-- Docs that cannot drift: bindings declare the keys of their options tables (OptionKeys),
-- reject any other key naming the declared ones, and scripts/lua_api.lua --check fails when
-- a documented option table and the declared keys differ.
local T = require("iwm.test")

T.case("declared keys: listed, enforced, named in errors", function()
  local keys = iwm._option_keys()
  T.eq(keys["iwm.progress"], {"force_tty", "label", "total"})
  if iwm.sim then T.eq(keys["iwm.sim.pool"], {"assemblies", "demos", "scene", "seed"}) end
  T.fails(function() iwm.progress{total = 1, lable = "x"} end,
          "^iwm.progress: unknown option 'lable' %(expected one of: force_tty, label, total%)$")
  if iwm.render then
    -- The declared keys, not only those read before the bad one, are listed.
    T.fails(function() iwm.render.box{size = {1, 1, 1}, bogus = 1} end,
            "iwm.render.box: unknown option 'bogus' %(expected one of: size, subdivisions%)")
  end
  if iwm.nn then
    T.fails(function() iwm.nn.linear{input = 1, output = 1, seeed = 1} end,
            "iwm.nn.linear: unknown option 'seeed' %(expected one of: bias, init, input, output, seed%)")
    -- Errors name the Lua method, not the C++ op behind it.
    local err = T.fails(function() iwm.nn.tape():input(iwm.nn.tensor{{1}}).relu(3) end, "Var:relu")
    T.ok(not err:find("nn::", 1, true), err)
  end
  if iwm.assets then
    T.fails(function() iwm.assets.mesh{vertices = {}, faces = {}, colour = 1} end,
            "^iwm.assets.mesh: unknown option 'colour'")
  end
end)

-- Copies what the generator reads into a scratch root, so a drift can be planted there.
local function scratch_root()
  local dir = T.tmpdir()
  local root = iwm.root
  local cmd = string.format("mkdir -p '%s/engine' '%s/docs' && cp -r '%s/engine/bind' '%s/engine/' && "
                            .. "cp -r '%s/lua' '%s/' && cp '%s/docs/lua-api.md' '%s/docs/'",
                            dir, dir, root, dir, root, dir, root, dir)
  T.ok(os.execute(cmd), cmd)
  return dir
end

local function check(root)
  local cmd = string.format("IWM_ROOT='%s' '%s' '%s/scripts/lua_api.lua' --check 2>&1", root, arg[-1],
                            iwm.root)
  local p = io.popen(cmd)
  local out = p:read("a")
  local ok = p:close()
  return ok, out
end

local function edit(path, from, to)
  local f = assert(io.open(path, "r"))
  local s = f:read("a"); f:close()
  local at = s:find(from, 1, true)
  T.ok(at, "found in " .. path .. ": " .. from)
  s = s:sub(1, at - 1) .. to .. s:sub(at + #from)
  f = assert(io.open(path, "w")); f:write(s); f:close()
end

T.case("lua_api --check fails when a documented option and the binding disagree", function()
  if not iwm.sim then T.skip("needs iwm.sim") end
  local root = scratch_root()
  local ok, out = check(root)
  T.ok(ok, "the unmodified copy passes:\n" .. out)
  -- Document a key the binding does not take, and drop one it does.
  edit(root .. "/engine/bind/bind_sim.cpp", "iwm.sim.pool{assemblies=, scene=, seed=, demos=}",
       "iwm.sim.pool{assemblies=, scene=, seed=, envs=}")
  ok, out = check(root)
  T.ok(not ok, "the check fails:\n" .. out)
  T.ok(out:find("iwm.sim.pool: option 'envs' is documented (engine/bind/bind_sim.cpp) but not accepted",
                1, true), out)
  T.ok(out:find("iwm.sim.pool: option 'demos' is accepted but not documented", 1, true), out)
  T.ok(out:find("docs/lua-api.md is stale", 1, true), "and the document no longer matches:\n" .. out)
end)

T.run()
