-- timeout: 60
-- help() and iwm.complete (the REPL's Tab): the text comes from the export lists the binary
-- was built from, the same that generate docs/lua-api.md.
local T = require("iwm.test")
local api = require("iwm.api")

T.case("help shows the documented signature and description", function()
  local s = iwm.help_text(iwm.progress)
  T.ok(s:find("iwm.progress{total=, label=, force_tty=}", 1, true), s)
  T.ok(s:find("a progress line with count, rate and ETA", 1, true), s)
  T.ok(s:find("engine/bind/bind_core.cpp", 1, true), "it names the source: " .. s)
  T.eq(iwm.help_text("iwm.progress"), s, "by value or by name")
  T.eq(iwm.help_text("iwm.progress()"), s)
  local train = require("iwm.train")
  local run = iwm.help_text(train.run)
  T.ok(run:find("^train.run{pool=, layout=, agent=, steps="), run)
  T.eq(iwm.help_text("train.run"), run)
  T.eq(iwm.help_text("iwm.train.run"), run)
  local set = iwm.help_text("t:set")
  T.ok(set:find("t:get(r, c) / t:set(r, c, v)", 1, true), "one line documenting two: " .. set)
  if iwm.sim then
    local pool = iwm.help_text(iwm.sim.pool)
    T.ok(pool:find("^iwm.sim.pool{assemblies=, scene=, seed=, demos=}\n  a Pool of #assemblies envs"),
         pool)
    T.ok(iwm.help_text("pool:step"):find("^pool:step%(actions%)"))
    T.ok(iwm.help_text("env:set_reset"):find("reset distribution", 1, true))
  end
  if iwm.nn then
    -- A method found from the function value, through its type's metatable.
    local m = iwm.nn.linear{input = 2, output = 1, seed = 1}
    T.ok(iwm.help_text(m.forward):find("^m:forward%(v"), iwm.help_text(m.forward))
  end
end)

T.case("help lists modules and a module's functions, and prints", function()
  local all = iwm.help_text()
  for _, m in ipairs({"iwm ", "iwm.curriculum", "iwm.train", "iwm.reward"}) do
    T.ok(all:find("\n  " .. m, 1, true), "help() lists " .. m .. ":\n" .. all)
  end
  for _, m in ipairs(iwm.modules) do T.ok(all:find("\n  iwm." .. m, 1, true), m) end
  local core = iwm.help_text(iwm)
  T.ok(core:find("\n  iwm.json.encode(value [, indent])", 1, true), core)
  T.ok(iwm.help_text("iwm.curriculum"):find("curriculum.register(kind, from_state)", 1, true))
  T.eq(iwm.help_text(require("iwm.curriculum")), iwm.help_text("iwm.curriculum"))
  local printed = {}
  local real = print
  print = function(...) printed[#printed + 1] = table.concat({...}, "\t") end
  local ok, err = pcall(help, "iwm.progress")
  print = real
  T.ok(ok, err)
  T.eq(printed, {iwm.help_text("iwm.progress")}, "help prints its text once, returns nothing")
  T.eq(help, iwm.help)
end)

T.case("every documented entry has help, from the same text as docs/lua-api.md", function()
  -- The embedded comment blocks must be the files' own (a stale build fails here), and
  -- help finds every entry the generator writes.
  local embedded = {}
  for _, s in ipairs(iwm._api_sources()) do embedded[s[1]] = s[2] end
  local n = 0
  for _, src in ipairs(api.sources(iwm.root)) do
    T.ok(embedded[src.path], "embedded: " .. src.path)
    for _, e in ipairs(src.entries) do
      local s = iwm.help_text(e.name)
      local at = s:find(e.sig, 1, true)
      T.ok(at == 1 or (at and s:sub(at - 1, at - 1) == "\n"),
           "help '" .. e.name .. "' shows its signature on a line of its own: " .. s)
      n = n + 1
    end
    local _, from_binary = api.parse(embedded[src.path], src.prefix, src.lua_module)
    T.eq(#from_binary, #src.entries, src.path .. ": the binary's text parses to the same entries")
  end
  T.ok(n > 150, "entries checked: " .. n)
end)

T.case("unknown names and values are errors naming help", function()
  T.fails(function() iwm.help_text("iwm.sim.no_such_function") end,
          "^help: no documentation for 'iwm.sim.no_such_function' %(help%(%) lists the modules%)")
  T.fails(function() iwm.help_text(nil) end, "help: cannot document a nil value")
  T.fails(function() iwm.help_text(function() end) end, "help: this function is not documented")
  T.fails(function() iwm.help_text({}) end, "help: this table is not an iwm module")
  T.fails(function() help(42) end, "help: cannot document a number value")
end)

T.case("completion of globals, fields and methods", function()
  T.eq(iwm.complete("iwm.prog"), {"iwm.progress"})
  T.eq(iwm.complete("string.for"), {"string.format"})
  T.eq(iwm.complete("iwm.json."), {"iwm.json.decode", "iwm.json.encode", "iwm.json.null",
                                   "iwm.json.read", "iwm.json.write"})
  local globals = iwm.complete("")
  T.ok(#globals > 10, "globals")
  for _, g in ipairs({"help", "iwm", "print", "string"}) do
    local found = false
    for _, x in ipairs(globals) do found = found or x == g end
    T.ok(found, "global " .. g)
  end
  T.eq(iwm.complete("hel"), {"help"})
  if iwm.sim then
    local sim = iwm.complete("iwm.sim.")
    local found = false
    for _, x in ipairs(sim) do found = found or x == "iwm.sim.pool" end
    T.ok(found, "iwm.sim. completes to iwm.sim.pool: " .. table.concat(sim, " "))
    T.eq(iwm.complete("iwm.sim.po"), {"iwm.sim.pool"})
  end
  -- Methods of userdata through the metatable's __index table; ':' offers functions only.
  _G.P_test = iwm.progress{total = 2}
  T.eq(iwm.complete("P_test:adv"), {"P_test:advance"})
  local methods = iwm.complete("P_test:")
  T.ok(#methods >= 5, table.concat(methods, " "))
  _G.P_test = nil
  if iwm.agent then
    -- The Agent's __index is a function; its methods are found beside its metatable.
    _G.A_test = iwm.agent.new{preset = "1M", use_depth = false, prop_dim = 4, action_dim = 2}
    T.eq(iwm.complete("A_test:upd"), {"A_test:update"})
    _G.A_test = nil
  end
  _G.T_test = {alpha = 1, alps = function() end, _hidden = 2}
  T.eq(iwm.complete("T_test.al"), {"T_test.alpha", "T_test.alps"})
  T.eq(iwm.complete("T_test:al"), {"T_test:alps"})
  T.eq(iwm.complete("T_test._"), {"T_test._hidden"})
  _G.T_test = nil
  T.eq(iwm.complete("no_such_global."), {})
  T.eq(iwm.complete("1 + "), {})
  T.fails(function() iwm.complete(nil) end, "iwm.complete: text must be a string")
end)

T.run()
