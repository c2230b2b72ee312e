-- A small assertion library for Lua tests run by `iwm` under ctest.
--   local T = require("iwm.test")
--   T.case(name, fn)       registers a case: T.case("sum", function() T.eq(1 + 1, 2) end)
--   T.run()                runs the cases, prints "N passed, M failed", exits non-zero on failure
-- Assertions:
--   T.ok(v, msg)           v is true
--   T.eq(a, b, msg)        deep equality
--   T.near(a, b, tol, msg) |a - b| <= tol
--   T.fails(fn, pattern)   fn raises an error matching the Lua pattern; returns the message
--   T.skip(reason)         ends the case as skipped (the reason is printed)
--   T.tmpdir()             a fresh directory under IWM_TEST_TMP
--   T.shared_dir()         ../shared when present (else nil: skip the case)
local T = {}
local cases = {}
local SKIP = {}

function T.case(name, fn) cases[#cases + 1] = {name = name, fn = fn} end

local function fail(msg, level) error(msg, (level or 1) + 2) end

function T.ok(v, msg)
  if not v then fail("expected a true value" .. (msg and (": " .. msg) or ""), 1) end
  return v
end

local function deep_eq(a, b)
  if a == b then return true end
  if type(a) ~= "table" or type(b) ~= "table" then return false end
  for k, v in pairs(a) do if not deep_eq(v, b[k]) then return false end end
  for k in pairs(b) do if a[k] == nil then return false end end
  return true
end

function T.eq(a, b, msg)
  if not deep_eq(a, b) then
    fail(string.format("expected %s, got %s%s", iwm.inspect(b), iwm.inspect(a),
                       msg and (" (" .. msg .. ")") or ""), 1)
  end
end

function T.near(a, b, tol, msg)
  if type(a) ~= "number" or type(b) ~= "number" or math.abs(a - b) > tol then
    fail(string.format("expected %s within %g of %s%s", tostring(a), tol, tostring(b),
                       msg and (" (" .. msg .. ")") or ""), 1)
  end
end

-- fn must raise an error whose message matches the Lua pattern; returns the message.
function T.fails(fn, pattern)
  local ok, err = pcall(fn)
  if ok then fail("expected an error matching '" .. pattern .. "', got success", 1) end
  err = tostring(err)
  if not err:find(pattern) then
    fail("error '" .. err .. "' does not match '" .. pattern .. "'", 1)
  end
  return err
end

function T.skip(reason) error({[SKIP] = reason or "skipped"}, 0) end

function T.tmpdir()
  local base = os.getenv("IWM_TEST_TMP") or "/tmp"
  local dir = string.format("%s/lua_%d_%d", base, os.time(), math.random(1, 1 << 30))
  os.execute("mkdir -p '" .. dir .. "'")
  return dir
end

function T.shared_dir()
  local d = os.getenv("IWM_SHARED_DIR")
  if d and io.open(d .. "/docs/DESIGN.md", "r") then return d end
  return nil
end

function T.run()
  local passed, failed, skipped = 0, 0, 0
  for _, c in ipairs(cases) do
    local t0 = iwm.clock()
    local ok, err = xpcall(c.fn, function(e)
      if type(e) == "table" and e[SKIP] then return e end
      return debug.traceback(tostring(e), 2)
    end)
    local dt = iwm.clock() - t0
    if ok then
      passed = passed + 1
      print(string.format("[ ok   ] %s (%.2fs)", c.name, dt))
    elseif type(err) == "table" and err[SKIP] then
      skipped = skipped + 1
      print(string.format("[ skip ] %s: %s", c.name, err[SKIP]))
    else
      failed = failed + 1
      print(string.format("[ FAIL ] %s\n%s", c.name, err))
    end
  end
  print(string.format("%d passed, %d failed, %d skipped", passed, failed, skipped))
  os.exit(failed == 0 and 0 or 1)
end

return T
