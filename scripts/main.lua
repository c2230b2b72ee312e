-- The main job on its embedded default. Until the training recipes exist this exercises
-- what the engine has: the modules that are built, the worker pool, safetensors and the
-- progress line, and it reports what each built module offers.
--   iwm scripts/main.lua
local T0 = iwm.clock()
print(string.format("InsertionWM %s, %d worker threads, root %s", iwm.version, iwm.threads(),
                    iwm.root))
print("modules built: core" .. (#iwm.modules > 0 and (", " .. table.concat(iwm.modules, ", ")) or ""))


-- Safetensors round trip of a small tensor set, written atomically.
local dir = os.getenv("TMPDIR") or "/tmp"
local path = dir .. "/iwm_main_check.safetensors"
local n = 1000
local data = {}
for i = 1, n do data[i] = math.sin(i) end
iwm.save_tensors(path, {x = {dtype = "F32", shape = {n}, data = data}}, {job = "main"})
local t, meta = iwm.load_tensors(path)
assert(#t.x.data == n and meta.job == "main")
os.remove(path)
print("safetensors round trip: ok")

local p = iwm.progress{total = 50, label = "demo"}
for _ = 1, 50 do p:advance() end
p:finish()
print(string.format("done in %.2f s", iwm.clock() - T0))
