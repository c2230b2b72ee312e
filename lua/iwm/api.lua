-- The export lists at the top of engine/bind/bind_*.cpp and lua/iwm/*.lua, parsed: the one
-- source of docs/lua-api.md (scripts/lua_api.lua) and of the REPL's help() (iwm.help), so the
-- two cannot say different things. The binary carries the comment blocks it was built from
-- (engine/bind/embed_api.cmake writes them into iwm._api_sources() at build time), so help()
-- works from a fresh build or an installed tree with no source files at hand; the generator
-- reads the files themselves, since it is what checks them.
--   local api = require("iwm.api")
--   api.parse(text, prefix, lua_module) -> title, entries {sig=, text=, name=, names=, keys=}
--                               one file's leading comment block; name: the callable part of
--                               sig ("iwm.sim.pool", "pool:step", "train.evaluate"), names:
--                               all of them when one line documents several; keys:
--                               the documented option keys of an option table in sig, a set,
--                               with keys["..."] when the list ends in "..."
--   api.sources([root])         -> {{path=, text=, lua_module=, title=, entries=}, ...}: the
--                               files under root (read now), or without root the text
--                               embedded in the binary
local api = {}

-- Files that add functions to the iwm table itself rather than to a module of their own.
local IWM_PARTS = {["lua/iwm/prelude.lua"] = true, ["lua/iwm/help.lua"] = true}

-- The documented keys of the last {k=, ...} table in a signature, or nil.
local function option_keys(sig)
  local found
  for body in sig:gmatch("%b{}") do
    local keys, any = {}, false
    for k in body:gmatch("([%a_][%w_]*)%s*=") do keys[k] = true; any = true end
    if body:find("...", 1, true) then keys["..."] = true end
    if any then found = keys end
  end
  return found
end

local function balanced(s)
  local _, open_b = s:gsub("{", ""); local _, close_b = s:gsub("}", "")
  local _, open_p = s:gsub("%(", ""); local _, close_p = s:gsub("%)", "")
  return open_b <= close_b and open_p <= close_p
end

-- The signature at the start of item: iwm.a.b(...), iwm.a.b{...}, iwm.a.b, obj:m(...),
-- obj:m{...}, obj.field:m(...), and in Lua modules mod.f(...) / mod.f{...}.
local function head_of(item, lua_module)
  local head = item:match("^(iwm%.[%w_%.%/]+%b())") or item:match("^(iwm%.[%w_%.%/]+%b{})")
               or item:match("^(iwm%.[%w_%.%/]+)") or item:match("^([%w_%.]+:[%w_]+%b())")
               or item:match("^([%w_%.]+:[%w_]+%b{})")
  if not head and lua_module then
    head = item:match("^([%w_]+%.[%w_]+%b())") or item:match("^([%w_]+%.[%w_]+%b{})")
  end
  if head and (item:sub(1, 4) == "iwm." or item:match("^[%w_%.]+:") or lua_module) then return head end
end

-- A file's comment block as items: an item is a line indented by 2 to 5 spaces, with the
-- more-indented lines under it; a signature left open at the end of its line ("f{a=,")
-- takes the next lines until its brackets close.
local function items_of(text, prefix)
  local items, title = {}, nil
  for line in text:gmatch("[^\n]*") do
    local body = line:match("^" .. prefix .. "(.*)$")
    if not body then break end
    if not title then title = body:gsub("^%s+", "") end
    local indent, item = body:match("^(%s%s+)(%S.*)$")
    if item then
      local last = items[#items]
      if #indent > 5 and last then
        if last.open then
          last.line = last.line .. " " .. item
          last.open = not balanced(last.line)
        else
          last.more[#last.more + 1] = item
        end
      else
        items[#items + 1] = {line = item, more = {}, open = not balanced(item)}
      end
    end
  end
  return title, items
end

function api.parse(text, prefix, lua_module)
  local entries = {}
  local title, items = items_of(text, prefix)
  for _, it in ipairs(items) do
    local item = it.line
    local head = head_of(item, lua_module)
    if head then
      local names = {head:match("^([%w_%.:%/]+)")}
      local rest = item:sub(#head + 1)
      -- "a(), b(), c(i) text": several functions that share one description.
      while true do
        local sep, more = rest:match("^(%s*[,/]%s*)(.*)$")
        local h = more and head_of(more, lua_module)
        if not h then break end
        head = head .. sep .. h
        names[#names + 1] = h:match("^([%w_%.:%/]+)")
        rest = more:sub(#h + 1)
      end
      rest = rest:gsub("^%s+", "")
      if #it.more > 0 then rest = (rest == "" and "" or rest .. " ") .. table.concat(it.more, " ") end
      entries[#entries + 1] = {sig = head, text = rest, name = names[1], names = names,
                               keys = option_keys(head)}
    elseif #entries > 0 then
      local e = entries[#entries]
      local add = table.concat({item, table.unpack(it.more)}, " ")
      e.text = (e.text == "" and "" or e.text .. " ") .. add
    end
  end
  return title, entries
end

local function list(dir, pattern)
  local out = {}
  local p = io.popen("ls '" .. dir .. "' 2>/dev/null")
  for name in p:lines() do if name:match(pattern) then out[#out + 1] = name end end
  p:close()
  table.sort(out)
  return out
end

local function read(path)
  local f = assert(io.open(path, "r"), "iwm.api: cannot open " .. path)
  local s = f:read("a"); f:close(); return s
end

local function source(path, text)
  local cpp = path:match("%.cpp$") ~= nil
  local s = {path = path, text = text, prefix = cpp and "//" or "%-%-",
             lua_module = not cpp and not IWM_PARTS[path]}
  s.title, s.entries = api.parse(text, s.prefix, s.lua_module)
  return s
end

function api.sources(root)
  local out = {}
  if root then
    for _, f in ipairs(list(root .. "/engine/bind", "^bind_.*%.cpp$")) do
      out[#out + 1] = source("engine/bind/" .. f, read(root .. "/engine/bind/" .. f))
    end
    for _, f in ipairs(list(root .. "/lua/iwm", "%.lua$")) do
      out[#out + 1] = source("lua/iwm/" .. f, read(root .. "/lua/iwm/" .. f))
    end
  else
    for _, s in ipairs(iwm._api_sources()) do out[#out + 1] = source(s[1], s[2]) end
    table.sort(out, function(a, b) return a.path < b.path end)
  end
  return out
end

return api
