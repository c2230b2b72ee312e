-- Help and completion for the REPL, loaded by the prelude. help() reads the export lists the
-- binary was built from (lua/iwm/api.lua), the same text docs/lua-api.md is generated from.
-- Exports:
--   iwm.help([x])              prints the documentation of x: a function (iwm.sim.pool), its
--                              name as a string ("iwm.sim.pool", "pool:step", "train.run"), a
--                              module (iwm.sim, "iwm.train") or an object (its methods); with
--                              no argument, lists the modules. Also the global `help`
--   iwm.help_text([x])         the text iwm.help prints; an unknown name is an error naming it
--   iwm.complete(text)         the completions of the end of a line: globals, fields of tables
--                              and methods of objects (through their metatable's __index),
--                              sorted, each the whole word ("iwm.sim." -> "iwm.sim.pool", ...);
--                              Tab in the REPL calls it
local api = require("iwm.api")

local help = {}
local index -- name -> {{entry=, source=, module=}, ...} (a name may be documented twice)
local modules -- {{name=, title=, sources={...}}, ...} in source order

-- The module a source documents: engine/bind/bind_sim_scene.cpp -> "iwm.sim",
-- bind_core.cpp -> "iwm", lua/iwm/train.lua -> "iwm.train".
local function module_of(src)
  local layer = src.path:match("^engine/bind/bind_([%a]+)")
  if layer then
    if layer == "core" or layer == "array" then return "iwm" end
    return "iwm." .. layer
  end
  if not src.lua_module then return "iwm" end
  return "iwm." .. src.path:match("([%w_]+)%.lua$")
end

-- A module's one-line title: the first sentence of its file's comment block, without the
-- "Lua module iwm.x:" lead.
local function title_of(src)
  local lines = {}
  for line in src.text:gmatch("[^\n]+") do
    local body = line:match("^" .. src.prefix .. "(.*)$")
    if not body or body:match("^%s%s") then break end
    lines[#lines + 1] = body:gsub("^%s+", "")
  end
  local t = table.concat(lines, " "):gsub("^Lua module [^:]*:%s*", ""):gsub("^Lua type [^:]*:%s*", "")
  t = t:match("^(.-[%.:])%s") or t:match("^(.-)%s*Exports:") or t
  t = t:gsub("%s*Exports:$", ""):gsub("[%.:]$", "")
  if #t > 72 then t = t:sub(1, 69) .. "..." end
  return t
end

-- The documented prefix of an object type's methods: its metatable's __name, last part,
-- lower case ("sim.Pool" -> "pool", "Progress" -> "progress").
local function method_prefix(mt)
  local n = type(mt) == "table" and mt.__name
  if type(n) ~= "string" then return nil end
  return (n:match("([%w_]+)$") or n):lower()
end

local function build()
  if index then return end
  index, modules = {}, {}
  local by_name = {}
  for _, src in ipairs(api.sources()) do
    local m = module_of(src)
    if not by_name[m] then
      by_name[m] = {name = m, title = title_of(src), sources = {}}
      modules[#modules + 1] = by_name[m]
    end
    table.insert(by_name[m].sources, src)
    if src.path == "engine/bind/bind_core.cpp" then
      by_name[m].title = "the engine: seeds, threads, logging, progress, JSON, files, Array, help"
    end
    for _, e in ipairs(src.entries) do
      local base, alts = e.name:match("^(.-[%.:])([%w_%/]+)$")
      local names = {}
      if alts and alts:find("/", 1, true) then
        names[1] = e.name  -- as written, "iwm.log.debug/info/warn/error", and each one
        for alt in alts:gmatch("[^/]+") do names[#names + 1] = base .. alt end
      else
        names[1] = e.name
      end
      for _, extra in ipairs(e.names or {}) do
        if extra ~= e.name then names[#names + 1] = extra end
      end
      local hit = {entry = e, source = src, module = m}
      local function add(n)
        index[n] = index[n] or {}
        table.insert(index[n], hit)
      end
      for _, n in ipairs(names) do
        add(n)
        -- Lua modules document themselves as train.run; iwm.train.run finds them too.
        if src.lua_module and n:match("^[%w_]+%.") then add("iwm." .. n) end
      end
    end
  end
  table.sort(modules, function(a, b) return a.name < b.name end)
end

local function format_entry(hits)
  local out = {}
  for _, hit in ipairs(hits) do
    local text = hit.entry.text ~= "" and hit.entry.text or "(no description)"
    out[#out + 1] = string.format("%s\n  %s\n  (%s; docs/lua-api.md)", hit.entry.sig, text,
                                  hit.source.path)
  end
  return table.concat(out, "\n")
end

local function format_module(m)
  local out = {m.name .. ": " .. m.title}
  for _, src in ipairs(m.sources) do
    for _, e in ipairs(src.entries) do out[#out + 1] = "  " .. e.sig end
  end
  out[#out + 1] = "help \"<name>\" shows one of them"
  return table.concat(out, "\n")
end

local function module_list()
  local out = {"Modules (help \"iwm.sim\" lists one, help(iwm.sim.pool) or help \"pool:step\" shows a function):"}
  for _, m in ipairs(modules) do out[#out + 1] = string.format("  %-16s %s", m.name, m.title) end
  return table.concat(out, "\n")
end

local function find_module(name)
  for _, m in ipairs(modules) do
    if m.name == name or m.name == "iwm." .. name then return m end
  end
end

-- The documented name of a function value: searched in the iwm table, the loaded iwm.*
-- Lua modules and the methods of the registered object types.
local function name_of_function(f)
  local seen = {}
  local function walk(t, prefix, depth)
    if seen[t] or depth > 3 then return nil end
    seen[t] = true
    for k, v in pairs(t) do
      if type(k) == "string" then
        if v == f and index[prefix .. k] then return prefix .. k end
        if type(v) == "table" and getmetatable(v) == nil then
          local n = walk(v, prefix .. k .. ".", depth + 1)
          if n then return n end
        end
      end
    end
  end
  local n = walk(iwm, "iwm.", 0)
  if n then return n end
  for mod, t in pairs(package.loaded) do
    if type(mod) == "string" and mod:match("^iwm%.") and type(t) == "table" then
      n = walk(t, mod .. ".", 1)
      if n then return n end
    end
  end
  -- A method: its name after the colon, in the type's own module.
  for tname, mt in pairs(debug.getregistry()) do
    if type(tname) == "string" and tname:match("^iwm%.") and type(mt) == "table"
        and type(mt.__index) == "table" then
      for k, v in pairs(mt.__index) do
        if v == f then
          local module = tname:match("^(.*)%.[^%.]+$")
          local want = method_prefix(mt)
          local fallback
          for name, hits in pairs(index) do
            if name:match(":" .. k .. "$") and hits[1].module == module then
              if want and name:lower() == want .. ":" .. k then return name end
              fallback = fallback or name
            end
          end
          if fallback then return fallback end
        end
      end
    end
  end
end

-- The methods documented for an object, by its type's display name (Pool -> pool:...).
local function object_text(v)
  local mt = getmetatable(v)
  local prefix = method_prefix(mt)
  if not prefix then return nil end
  local display = mt.__name
  prefix = prefix .. ":"
  local names = {}
  for name in pairs(index) do
    if name:sub(1, #prefix):lower() == prefix then names[#names + 1] = name end
  end
  if #names == 0 then return nil end
  table.sort(names)
  local out = {display .. " methods:"}
  for _, n in ipairs(names) do out[#out + 1] = "  " .. index[n][1].entry.sig end
  return table.concat(out, "\n")
end

function help.text(...)
  build()
  if select("#", ...) == 0 then return module_list() end
  local x = ...
  local t = type(x)
  if t == "string" then
    local name = x:gsub("%s+", ""):gsub("%(%)$", "")
    if index[name] then return format_entry(index[name]) end
    local m = find_module(name)
    if m then return format_module(m) end
    error(string.format("help: no documentation for '%s' (help() lists the modules)", x), 3)
  elseif t == "function" then
    local name = name_of_function(x)
    if name then return format_entry(index[name]) end
    error("help: this function is not documented (not an iwm function?)", 3)
  elseif t == "table" then
    if x == iwm then return format_module(find_module("iwm")) end
    for _, m in ipairs(modules) do
      local v = m.name == "iwm" and iwm or iwm[m.name:sub(5)] or package.loaded[m.name]
      if v == x then return format_module(m) end
    end
    error("help: this table is not an iwm module", 3)
  elseif t == "userdata" then
    local s = object_text(x)
    if s then return s end
    error("help: no documented methods for " .. tostring(x), 3)
  end
  error(string.format("help: cannot document a %s value (a misspelt name?)", t), 3)
end

function help.help(...)
  print(help.text(...))
end

-- ---- completion ----

local function resolve(path)
  local v = _G
  for part in path:gmatch("[^%.]+") do
    local ok, nv = pcall(function() return v[part] end)
    if not ok or nv == nil then return nil end
    v = nv
  end
  return v
end

-- Keys reachable by v.key or v:key: its own (tables) and its metatables' __index tables.
local function keys_of(v, methods_only, out)
  local depth = 0
  local function add(t)
    for k, val in pairs(t) do
      if type(k) == "string" and k:match("^[%a_][%w_]*$")
          and (not methods_only or type(val) == "function") then
        out[k] = true
      end
    end
  end
  if type(v) == "table" then add(v) end
  local mt = getmetatable(v)
  -- A type whose __index is a function (the Agent: it also serves agent.model) keeps its
  -- methods in the registry beside its metatable, as "<metatable name>.methods".
  if type(mt) == "table" and type(mt.__index) == "function" then
    for tname, t in pairs(debug.getregistry()) do
      if t == mt and type(tname) == "string" then
        local methods = debug.getregistry()[tname .. ".methods"]
        if type(methods) == "table" then add(methods) end
      end
    end
  end
  while type(mt) == "table" and type(mt.__index) == "table" and depth < 8 do
    add(mt.__index)
    mt = getmetatable(mt.__index)
    depth = depth + 1
  end
end

function help.complete(text)
  if type(text) ~= "string" then
    error("iwm.complete: text must be a string (got " .. type(text) .. ")", 2)
  end
  local head, sep, partial = text:match("^(.-)([%.:])([%w_]*)$")
  local scope, methods_only
  if head then
    if not head:match("^[%a_][%w_]*$") and not head:match("^[%a_][%w_]*[%.%w_]*[%w_]$") then return {} end
    scope = resolve(head)
    if scope == nil then return {} end
    methods_only = sep == ":"
  else
    partial = text:match("^[%a_][%w_]*$") or (text == "" and "")
    if not partial then return {} end
    head, sep, scope = "", "", _G
  end
  local keys = {}
  keys_of(scope, methods_only, keys)
  local out = {}
  for k in pairs(keys) do
    if k:sub(1, #partial) == partial and (k:sub(1, 1) ~= "_" or partial:sub(1, 1) == "_") then
      out[#out + 1] = head .. sep .. k
    end
  end
  table.sort(out)
  return out
end

iwm.help = help.help
iwm.help_text = help.text
iwm.complete = help.complete
_G.help = help.help

return help
