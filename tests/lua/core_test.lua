-- timeout: 60
-- The core part of the iwm module: every function works and fails with a named error.
local T = require("iwm.test")

T.case("version and modules", function()
  T.ok(type(iwm.version) == "string" and iwm.version:match("^%d+%.%d+%.%d+$"), iwm.version)
  T.ok(type(iwm.root) == "string")
  T.ok(type(iwm.modules) == "table")
end)

T.case("seed", function()
  iwm.set_seed(123)
  T.eq(iwm.seed(), 123)
  local a = math.random()
  iwm.set_seed(123)
  T.eq(math.random(), a, "math.random follows iwm.set_seed")
  T.fails(function() iwm.set_seed(-1) end, "iwm.set_seed: seed must be >= 0")
  T.fails(function() iwm.set_seed("x") end, "iwm.set_seed: seed must be an integer")
  T.fails(function() iwm.set_seed(1.5) end, "iwm.set_seed: seed must be an integer")
  T.fails(function() iwm.set_seed() end, "iwm.set_seed: wrong number of arguments")
end)

T.case("threads", function()
  local n = iwm.threads()
  T.ok(n >= 1)
  iwm.set_threads(2)
  T.eq(iwm.threads(), 2)
  iwm.set_threads(n)
  T.fails(function() iwm.set_threads(0) end, "iwm.set_threads: thread count out of range")
  T.fails(function() iwm.set_threads(100000) end, "out of range")
  T.fails(function() iwm.set_threads({}) end, "must be an integer")
end)

T.case("clock and log", function()
  local t0 = iwm.clock()
  T.ok(type(t0) == "number" and t0 >= 0)
  T.ok(iwm.clock() >= t0)
  iwm.log.info("a log line from", "core_test", 42)
  iwm.log.set_level("warn")
  iwm.log.info("not shown")
  iwm.log.set_level("info")
  T.fails(function() iwm.log.set_level("loud") end, "unknown level")
  T.fails(function() iwm.log.set_level() end, "wrong number of arguments")
end)

T.case("progress", function()
  local p = iwm.progress{total = 10, label = "work"}
  for i = 1, 10 do p:advance(1, "step " .. i) end
  local line = p:finish()
  T.ok(line:find("10/10"), line)
  T.ok(line:find("work"), line)
  T.ok(p:rate() > 0)
  T.fails(function() iwm.progress{total = 10, lable = "typo"} end, "unknown option 'lable'")
  T.fails(function() iwm.progress{label = "x"} end, "missing required option 'total'")
  T.fails(function() iwm.progress{total = "10"} end, "option 'total' must be a integer")
  T.fails(function() iwm.progress{total = -1} end, "must be >= 0")
  T.fails(function() iwm.progress(5) end, "options must be a table")
  T.fails(function() p.update({}, 1) end, "must be a iwm.Progress")
  T.fails(function() p:update(-3) end, "count must be >= 0")
  local q = iwm.progress{total = 1}
  q:close()
  T.fails(function() q:update(1) end, "was closed")
end)

T.case("save and load tensors", function()
  local dir = T.tmpdir()
  local path = dir .. "/t.safetensors"
  iwm.save_tensors(path, {
    w = {dtype = "F32", shape = {2, 2}, data = {1, 2, 3, 4.5}},
    h = {dtype = "F16", shape = {2}, data = {0.5, -2}},
    i = {dtype = "I64", shape = {3}, data = {1, -2, 3}},
    u = {dtype = "U16", shape = {1}, data = {65535}},
    b = {dtype = "U8", shape = {3}, data = "\1\2\3"},
  }, {format = "pt"})
  local t, meta = iwm.load_tensors(path)
  T.eq(t.w.shape, {2, 2})
  T.eq(t.w.data, {1, 2, 3, 4.5})
  T.eq(t.w.dtype, "F32")
  T.eq(t.h.data, {0.5, -2})
  T.eq(t.i.data, {1, -2, 3})
  T.eq(t.u.data, {65535})
  T.eq(t.b.data, {1, 2, 3})
  T.eq(meta.format, "pt")
  -- bad input: each names the thing and what was expected
  T.fails(function() iwm.save_tensors(path, {w = {shape = {3}, data = {1, 2}}}) end,
          "tensor 'w': data has 2 values %(expected 3")
  T.fails(function() iwm.save_tensors(path, {w = {dtype = "F33", shape = {1}, data = {1}}}) end,
          "unknown dtype")
  T.fails(function() iwm.save_tensors(path, {w = {shape = {1}, data = {1}, extra = 1}}) end,
          "unknown option 'extra'")
  T.fails(function() iwm.save_tensors(path, {w = {dtype = "I32", shape = {1}, data = {1.5}}}) end,
          "not an integer")
  T.fails(function() iwm.save_tensors(path, {w = {dtype = "U8", shape = {1}, data = {300}}}) end,
          "out of range")
  T.fails(function() iwm.save_tensors(path, {w = {dtype = "U8", shape = {2}, data = "x"}}) end,
          "data string has 1 bytes")
  T.fails(function() iwm.save_tensors(path, {w = {data = {1}}}) end, "missing required option 'shape'")
  T.fails(function() iwm.save_tensors(path, {w = {shape = {-1}, data = {}}}) end, "non%-negative")
  -- 2^80 elements: the count wrapped to 0 and an empty tensor of that shape was written
  T.fails(function() iwm.save_tensors(path, {w = {shape = {2^40, 2^40}, data = {}}}) end,
          "tensor 'w': shape %[1099511627776,1099511627776%] has too many elements")
  T.fails(function() iwm.save_tensors(path, {w = {shape = {2^70}, data = {}}}) end,
          "up to 2%^53 %(got")
  T.fails(function() iwm.save_tensors(path, 5) end, "tensors must be a table")
  T.fails(function() iwm.save_tensors(nil, {}) end, "path must be a string")
  T.fails(function() iwm.load_tensors(dir .. "/missing.safetensors") end, "cannot open")
  local f = io.open(dir .. "/junk.safetensors", "wb"); f:write("garbage!garbage!"); f:close()
  T.fails(function() iwm.load_tensors(dir .. "/junk.safetensors") end, "load_tensors")
  T.fails(function() iwm.load_tensors() end, "wrong number of arguments")
end)

T.case("json and files", function()
  local dir = T.tmpdir()
  local v = {name = "run", steps = {1, 2, 3}, nested = {ok = true, x = 0.25}, empty = {}}
  T.eq(iwm.json.decode(iwm.json.encode(v)), v)
  T.ok(iwm.json.encode({1, 2}, 2):find("\n"), "indent")
  iwm.json.write(dir .. "/r.json", v)
  T.eq(iwm.json.read(dir .. "/r.json"), v)
  T.eq(iwm.json.decode("[1,null,3]")[2], iwm.json.null)
  T.eq(iwm.json.encode({iwm.json.null}), "[null]")
  iwm.write_file(dir .. "/a.txt", "hello\0bytes")
  T.eq(iwm.read_file(dir .. "/a.txt"), "hello\0bytes")
  T.fails(function() iwm.json.encode({x = 0 / 0}) end, "value.x is %-?nan")
  T.fails(function() iwm.json.encode({f = print}) end, "value.f is a function")
  T.fails(function() iwm.json.encode({[{}] = 1}) end, "key of type table")
  T.fails(function() iwm.json.decode("{bad") end, "not valid JSON")
  T.fails(function() iwm.json.read(dir .. "/nope.json") end, "cannot open '.*nope.json'")
  T.fails(function() iwm.json.encode(1, 99) end, "indent out of range")
  T.fails(function() iwm.write_file(dir .. "/x", 5) end, "text must be a string")
  T.fails(function() iwm.read_file(dir .. "/missing") end, "cannot open")
  local deep = {}; local cur = deep
  for _ = 1, 100 do cur.x = {}; cur = cur.x end
  T.fails(function() iwm.json.encode(deep) end, "nesting too deep")
end)

T.case("arrays", function()
  local a = iwm.array({{1, 2, 3}, {4, 5, 6}})
  T.eq(a:shape(), {2, 3})
  T.eq(#a, 6); T.eq(a:size(), 6)
  T.eq(a[5], 5.0); T.eq(a:get(6), 6.0)
  a[1] = 9; a:set(2, -1)
  T.eq(a:row(1):totable(), {9, -1, 3})
  T.eq(a:totable(), {9, -1, 3, 4, 5, 6})
  T.near(a:stats().mean, 26 / 6, 1e-6)
  T.eq(iwm.array({1, 2, 3, 4}, {2, 2}):shape(), {2, 2})
  T.eq(iwm.array{shape = {2, 3}}:totable(), {0, 0, 0, 0, 0, 0})
  local b = iwm.array(a)
  b[1] = 0
  T.eq(a[1], 9.0, "iwm.array(array) copies")
  T.ok(tostring(a):find("iwm.Array%[2,3%]"))
  T.fails(function() return a[7] end, "index out of range %(got 7, expected 1..6%)")
  T.fails(function() a[0] = 1 end, "index out of range")
  T.fails(function() a[1] = 0 / 0 end, "must be finite")
  T.fails(function() a:row(3) end, "row out of range")
  T.fails(function() a:reshape({4, 2}) end, "cannot reshape %[2,3%] to %[4,2%]")
  T.fails(function() iwm.array({{1, 2}, {3}}) end, "must be a row of 2 numbers")
  T.fails(function() iwm.array("x") end, "must be an iwm.Array or a table")
  T.fails(function() iwm.array({1, "a"}) end, "must be a number")
  T.fails(function() iwm.array{shape = {-1}} end, "non%-negative")
  T.fails(function() a.get({}, 1) end, "must be a iwm.Array")
  a:close()
  T.fails(function() return a:size() end, "was closed")
end)

T.case("check_options", function()
  local spec = {n = "integer", name = "string?", f = "function?"}
  local o = iwm.check_options({n = 3}, spec, "my.fn")
  T.eq(o.n, 3)
  T.fails(function() iwm.check_options({n = 3, nme = "x"}, spec, "my.fn") end,
          "my.fn: unknown option 'nme'")
  T.fails(function() iwm.check_options({}, spec, "my.fn") end, "missing required option 'n'")
  T.fails(function() iwm.check_options({n = 1.5}, spec, "my.fn") end, "option 'n' must be a integer")
  T.fails(function() iwm.check_options(7, spec, "my.fn") end, "options must be a table")
end)

T.case("inspect", function()
  T.eq(iwm.inspect({1, 2, a = {b = "c"}}), '{1, 2, a = {b = "c"}}')
  local cyc = {}; cyc.self = cyc
  T.ok(iwm.inspect(cyc):find("cycle"))
end)

-- Issue 18.7: 100,000 levels of nesting crashed iwm.json.decode and iwm.json.read.
T.case("json nesting is bounded before parsing", function()
  local dir = T.tmpdir()
  local deep = string.rep("[", 100000) .. string.rep("]", 100000)
  T.fails(function() iwm.json.decode(deep) end,
          "iwm.json.decode: text nests arrays and objects too deeply %(expected at most 512 levels%)")
  iwm.write_file(dir .. "/deep.json", string.rep('{"a":', 100000) .. "1" .. string.rep("}", 100000))
  T.fails(function() iwm.json.read(dir .. "/deep.json") end, "iwm.json.read: '.*deep.json' nests")
  T.eq(#iwm.json.decode(string.rep("[", 500) .. "1" .. string.rep("]", 500)), 1, "500 levels are fine")
  T.eq(iwm.json.decode('["[[[[", "{{{"]'), {"[[[[", "{{{"}, "brackets in strings do not count")
end)

T.run()
