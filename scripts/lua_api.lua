-- Generates the reference part of docs/lua-api.md from the export lists at the top of
-- engine/bind/bind_*.cpp and lua/iwm/*.lua (parsed by lua/iwm/api.lua, which help() in the
-- REPL uses too), and checks it against the running `iwm` module, so the document cannot
-- drift from the code.
--   iwm scripts/lua_api.lua            rewrite docs/lua-api.md between the markers
--   iwm scripts/lua_api.lua --check    fail if the file is stale, if a function of the
--                                      live iwm table is undocumented, if a documented
--                                      function does not exist, or if a documented option
--                                      table and the keys its binding accepts differ
local root = iwm.root
local doc_path = root .. "/docs/lua-api.md"
local BEGIN, END = "<!-- generated:begin -->", "<!-- generated:end -->"

local api = require("iwm.api")

local function read(path)
  local f = assert(io.open(path, "r"), "lua_api: cannot open " .. path)
  local s = f:read("a"); f:close(); return s
end

local function generate()
  local out, names, tables = {}, {}, {}
  for _, src in ipairs(api.sources(root)) do
    local title, entries = src.title, src.entries
    if #entries > 0 then
      out[#out + 1] = "### `" .. src.path .. "`\n"
      out[#out + 1] = (title or "") .. "\n"
      out[#out + 1] = "| function | what it does |\n|---|---|"
      for _, e in ipairs(entries) do
        local text = e.text:gsub("|", "\\|")
        out[#out + 1] = string.format("| `%s` | %s |", e.sig:gsub("|", "\\|"), text)
        if not src.lua_module then
          -- A name documented twice (iwm.nn.tensor(rows), iwm.nn.tensor{rows=, ...}): the
          -- entry with the options table counts.
          for _, n in ipairs(e.names) do
            if not (tables[n] and tables[n].keys) then tables[n] = {keys = e.keys, path = src.path} end
          end
        end
        local name = not src.lua_module and e.sig:match("^(iwm[%w_%.%/]*)")
        if name then
          local base, alts = name:match("^(.*%.)([%w_%/]+)$")
          for alt in (alts or ""):gmatch("[^/]+") do names[base .. alt] = true end
        end
      end
      out[#out + 1] = ""
    end
  end
  return table.concat(out, "\n"), names, tables
end

local function sorted_keys(set)
  local out = {}
  for k in pairs(set) do if k ~= "..." then out[#out + 1] = k end end
  table.sort(out)
  return out
end

-- Each documented option table against the keys its binding declares (OptionKeys in
-- engine/bind, listed by iwm._option_keys()): a key documented but not accepted, or
-- accepted but not documented, is a problem. A table ending in "..." documents only some
-- keys (the rest are named elsewhere): its keys must be accepted, if the binding declares
-- them. A declared function documented without an option table is a problem too.
local function option_problems(tables)
  local problems, declared = {}, iwm._option_keys()
  for name, doc in pairs(tables) do
    local accepted = declared[name]
    if doc.keys and accepted then
      local set = {}
      for _, k in ipairs(accepted) do set[k] = true end
      for _, k in ipairs(sorted_keys(doc.keys)) do
        if not set[k] then
          problems[#problems + 1] = string.format("%s: option '%s' is documented (%s) but not accepted",
                                                  name, k, doc.path)
        end
      end
      if not doc.keys["..."] then
        for _, k in ipairs(accepted) do
          if not doc.keys[k] then
            problems[#problems + 1] = string.format("%s: option '%s' is accepted but not documented (%s)",
                                                    name, k, doc.path)
          end
        end
      end
    elseif doc.keys and not doc.keys["..."] then
      problems[#problems + 1] = string.format("%s: documents options {%s} but its binding declares no OptionKeys",
                                              name, table.concat(sorted_keys(doc.keys), ", "))
    end
  end
  for name, keys in pairs(declared) do
    local doc = tables[name]
    if not doc then
      problems[#problems + 1] = string.format("%s: takes options {%s} but is not documented", name,
                                              table.concat(keys, ", "))
    elseif not doc.keys then
      problems[#problems + 1] = string.format("%s: takes options {%s} but its documented signature shows none",
                                              name, table.concat(keys, ", "))
    end
  end
  return problems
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

local generated, documented, option_tables = generate()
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
  for _, p in ipairs(option_problems(option_tables)) do problems[#problems + 1] = p end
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
