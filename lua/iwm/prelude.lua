-- The Lua half of the `iwm` module, loaded by the host at start-up.
-- Exports:
--   iwm.inspect(value [, depth])         a readable one-line rendering of any value
--   iwm.check_options(opts, spec, fname) strict options for Lua-side functions: spec maps
--                                        key -> type name ("number", "integer", "string",
--                                        "boolean", "table", "function", "any"), with a
--                                        trailing "?" for optional keys. Unknown keys, wrong
--                                        types and missing required keys are errors naming
--                                        the key. Returns opts (or {} when nil and allowed).
local iwm = iwm

local function is_identifier(s)
  return type(s) == "string" and s:match("^[%a_][%w_]*$") ~= nil
end

local function inspect(v, depth, seen)
  depth = depth or 3
  seen = seen or {}
  local t = type(v)
  if t == "string" then return string.format("%q", v) end
  if t ~= "table" then return tostring(v) end
  if seen[v] then return "<cycle>" end
  local mt = getmetatable(v)
  if mt and mt.__tostring then return tostring(v) end
  if depth <= 0 then return "{...}" end
  seen[v] = true
  local parts, n = {}, #v
  for i = 1, n do parts[#parts + 1] = inspect(v[i], depth - 1, seen) end
  local keys = {}
  for k in pairs(v) do
    if not (math.type(k) == "integer" and k >= 1 and k <= n) then keys[#keys + 1] = k end
  end
  table.sort(keys, function(a, b) return tostring(a) < tostring(b) end)
  for _, k in ipairs(keys) do
    local ks = is_identifier(k) and k or ("[" .. inspect(k, 0, seen) .. "]")
    parts[#parts + 1] = ks .. " = " .. inspect(v[k], depth - 1, seen)
    if #parts > 64 then parts[#parts + 1] = "..."; break end
  end
  seen[v] = nil
  return "{" .. table.concat(parts, ", ") .. "}"
end
iwm.inspect = inspect

function iwm._repl_print(...)
  local out = {}
  for i = 1, select("#", ...) do out[i] = inspect((select(i, ...))) end
  print(table.concat(out, "\t"))
end

local function type_ok(value, want)
  if want == "any" then return true end
  if want == "integer" then return math.type(value) == "integer" end
  return type(value) == want
end

function iwm.check_options(opts, spec, fname)
  fname = fname or "options"
  if opts == nil then opts = {} end
  if type(opts) ~= "table" then
    error(string.format("%s: options must be a table (got %s)", fname, type(opts)), 3)
  end
  for k, v in pairs(opts) do
    local want = spec[k]
    if want == nil then
      local known = {}
      for key in pairs(spec) do known[#known + 1] = key end
      table.sort(known)
      error(string.format("%s: unknown option '%s' (expected one of: %s)", fname, tostring(k),
                          table.concat(known, ", ")), 3)
    end
    local base = want:gsub("%?$", "")
    if not type_ok(v, base) then
      error(string.format("%s: option '%s' must be a %s (got %s)", fname, k, base,
                          math.type(v) or type(v)), 3)
    end
  end
  for k, want in pairs(spec) do
    if want:sub(-1) ~= "?" and opts[k] == nil then
      error(string.format("%s: missing required option '%s'", fname, k), 3)
    end
  end
  return opts
end

-- help(), iwm.help_text and iwm.complete (the REPL's Tab) live in lua/iwm/help.lua.
require("iwm.help")

return iwm
