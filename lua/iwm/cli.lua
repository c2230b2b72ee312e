-- Command-line flags for shipped scripts: --name value or --name=value, strict.
--   local cli = require("iwm.cli")
--   cli.parse(arg, spec, usage)  spec = {name = {default, "help"}, ...}; the default's type
--                                (number, string, boolean) is the flag's type; unknown
--                                flags, missing values and bad numbers exit with the usage
--                                text; --help prints it. Returns a table name -> value.
local cli = {}

local function usage_text(spec, usage)
  local lines = {usage or "usage: iwm script.lua [flags]", "flags:"}
  local names = {}
  for k in pairs(spec) do names[#names + 1] = k end
  table.sort(names)
  for _, k in ipairs(names) do
    local d = spec[k][1]
    lines[#lines + 1] = string.format("  --%-18s %s (default: %s)", k:gsub("_", "-"), spec[k][2] or "",
                                      tostring(d))
  end
  return table.concat(lines, "\n")
end

function cli.parse(args, spec, usage)
  local out = {}
  for k, v in pairs(spec) do out[k] = v[1] end
  local function die(msg)
    io.stderr:write(msg .. "\n" .. usage_text(spec, usage) .. "\n")
    os.exit(2)
  end
  local i = 1
  while args and i <= #args do
    local a = args[i]
    if a == "--help" or a == "-h" then print(usage_text(spec, usage)); os.exit(0) end
    local name, value = a:match("^%-%-([%w%-_]+)=(.*)$")
    if not name then name = a:match("^%-%-([%w%-_]+)$") end
    if not name then die("unexpected argument '" .. a .. "'") end
    local key = name:gsub("%-", "_")
    local s = spec[key]
    if not s then die("unknown flag --" .. name) end
    if type(s[1]) == "boolean" and value == nil then
      out[key] = true
    else
      if value == nil then
        i = i + 1
        value = args[i]
        if value == nil then die("flag --" .. name .. " needs a value") end
      end
      if type(s[1]) == "number" then
        local v = tonumber(value)
        if not v then die("flag --" .. name .. " must be a number (got '" .. value .. "')") end
        out[key] = v
      elseif type(s[1]) == "boolean" then
        if value ~= "true" and value ~= "false" then die("flag --" .. name .. " must be true or false") end
        out[key] = value == "true"
      else
        out[key] = value
      end
    end
    i = i + 1
  end
  return out
end

return cli
