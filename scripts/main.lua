-- The main job on its embedded default: a short specialist run on a generated assembly
-- (the first of our default set, generated on first use), ending in a success-rate report.
-- Flags are passed to scripts/specialist.lua (try --help).
--   iwm scripts/main.lua [flags]
print(string.format("InsertionWM %s, %d worker threads, modules: core %s", iwm.version,
                    iwm.threads(), table.concat(iwm.modules, " ")))
for _, m in ipairs({"assets", "sim", "render", "agent"}) do
  if not iwm[m] then error("scripts/main.lua: this build lacks the " .. m .. " module") end
end
local chunk = assert(loadfile(iwm.root .. "/scripts/specialist.lua"))
chunk(table.unpack(arg))
