-- Generates the reference part of docs/lua-api.md from the export lists at the top of
-- engine/bind/bind_*.cpp and lua/iwm/*.lua, and checks it against the running `iwm`
-- module, so the document cannot drift from the code.
--   iwm scripts/lua_api.lua            rewrite docs/lua-api.md between the markers
--   iwm scripts/lua_api.lua --check    fail if the file is stale, if a function of the
--                                      live iwm table is undocumented, or if a documented
--                                      function does not exist
local root = iwm.root
local doc_path = root .. "/docs/lua-api.md"
local BEGIN, END = "<!-- generated:begin -->", "<!-- generated:end -->"

local function read(path)
  local f = assert(io.open(path, "r"), "lua_api: cannot open " .. path)
  local s = f:read("a"); f:close(); return s
end

local function list(dir, pattern)
  local out = {}
  local p = io.popen("ls '" .. dir .. "' 2>/dev/null")
  for name in p:lines() do if name:match(pattern) then out[#out + 1] = name end end
  p:close()
  table.sort(out)
  return out
end

-- Entries of one file's leading comment block: {sig=, text=}.
local function parse(path, prefix, lua_module)
  local entries, title = {}, nil
  for line in read(path):gmatch("[^\n]*") do
    local body = line:match("^" .. prefix .. "(.*)$")
    if not body then break end
    if not title then title = body:gsub("^%s+", "") end
    local indent, item = body:match("^(%s%s+)(%S.*)$")
    if item then
      local continuation = #indent > 5
      local head = item:match("^(iwm%.[%w_%.%/]+%b())") or item:match("^(iwm%.[%w_%.%/]+%b{})")
                   or item:match("^(iwm%.[%w_%.%/]+)") or item:match("^([%w_]+:[%w_]+%b())")
      if not head and lua_module then
        head = item:match("^([%w_]+%.[%w_]+%b())") or item:match("^([%w_]+%.[%w_]+%b{})")
      end
      if head and not continuation and (item:sub(1, 4) == "iwm." or item:match("^[%w_]+:") or lua_module) then
        local rest = item:sub(#head + 1):gsub("^%s+", "")
        entries[#entries + 1] = {sig = head, text = rest}
      elseif #entries > 0 then
        local e = entries[#entries]
        e.text = (e.text == "" and "" or e.text .. " ") .. item
      end
    end
  end
  return title, entries
end

local function sources()
  local files = {}
  for _, f in ipairs(list(root .. "/engine/bind", "^bind_.*%.cpp$")) do
    files[#files + 1] = {path = "engine/bind/" .. f, prefix = "//"}
  end
  for _, f in ipairs(list(root .. "/lua/iwm", "%.lua$")) do
    files[#files + 1] = {path = "lua/iwm/" .. f, prefix = "%-%-", lua_module = f ~= "prelude.lua"}
  end
  return files
end

local function generate()
  local out, names = {}, {}
  for _, src in ipairs(sources()) do
    local title, entries = parse(root .. "/" .. src.path, src.prefix, src.lua_module)
    if #entries > 0 then
      out[#out + 1] = "### `" .. src.path .. "`\n"
      out[#out + 1] = (title or "") .. "\n"
      out[#out + 1] = "| function | what it does |\n|---|---|"
      for _, e in ipairs(entries) do
        local text = e.text:gsub("|", "\\|")
        out[#out + 1] = string.format("| `%s` | %s |", e.sig:gsub("|", "\\|"), text)
        local name = not src.lua_module and e.sig:match("^(iwm[%w_%.%/]*)")
        if name then
          local base, alts = name:match("^(.*%.)([%w_%/]+)$")
          for alt in (alts or ""):gmatch("[^/]+") do names[base .. alt] = true end
        end
      end
      out[#out + 1] = ""
    end
  end
  return table.concat(out, "\n"), names
end

-- Every function reachable from the live iwm table, by dotted name.
local function live_functions()
  local found, seen = {}, {}
  local function walk(t, prefix, depth)
    if seen[t] or depth > 3 then return end
    seen[t] = true
    for k, v in pairs(t) do
      if type(k) == "string" and k:sub(1, 1) ~= "_" then
        if type(v) == "function" then found[prefix .. k] = true
        elseif type(v) == "table" and getmetatable(v) == nil then walk(v, prefix .. k .. ".", depth + 1) end
      end
    end
  end
  walk(iwm, "iwm.", 0)
  return found
end

local generated, documented = generate()
local text = read(doc_path)
local b, e = text:find(BEGIN, 1, true), text:find(END, 1, true)
assert(b and e, "lua_api: " .. doc_path .. " lacks the generated markers")
local new = text:sub(1, b + #BEGIN - 1) .. "\n" .. generated .. "\n" .. text:sub(e)

if arg[1] == "--check" then
  local problems = {}
  if new ~= text then problems[#problems + 1] = "docs/lua-api.md is stale: run `iwm scripts/lua_api.lua`" end
  local live = live_functions()
  for name in pairs(live) do
    if not documented[name] then problems[#problems + 1] = "undocumented function " .. name end
  end
  for name in pairs(documented) do
    local v = iwm
    for part in name:gmatch("[^%.]+") do if part ~= "iwm" then v = type(v) == "table" and v[part] or nil end end
    if v == nil then
      problems[#problems + 1] = "documented but missing: " .. name
    end
  end
  table.sort(problems)
  if #problems > 0 then
    for _, p in ipairs(problems) do print(p) end
    print("0 passed, 1 failed")
    os.exit(1)
  end
  print("docs/lua-api.md matches the bindings")
  print("1 passed, 0 failed")
else
  local f = assert(io.open(doc_path, "w")); f:write(new); f:close()
  print("wrote " .. doc_path)
end
