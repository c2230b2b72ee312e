-- The main job on its embedded default, in two parts:
--  1. the shipped specialist for our generated assembly 00001 (models/specialist-00001,
--     trained by scripts/specialist.lua; docs/results.md says how) evaluated from the hardest
--     reset, with a video of one episode (wrist depth beside an external view) and its report
--     in out/main/shipped;
--  2. a short specialist run of its own (the first assembly of our generated set, generated
--     on first use), ending in a success-rate report in out/specialist.
-- Flags are passed to scripts/specialist.lua (try --help), except these two:
--   --shipped-episodes N   evaluation episodes of the shipped specialist (default 20)
--   --no-shipped           skip part 1
--   iwm scripts/main.lua [flags]
print(string.format("InsertionWM %s, %d worker threads, modules: core %s", iwm.version,
                    iwm.threads(), table.concat(iwm.modules, " ")))
for _, m in ipairs({"assets", "sim", "render", "agent"}) do
  if not iwm[m] then error("scripts/main.lua: this build lacks the " .. m .. " module") end
end

local rest, episodes, shipped = {}, 20, true
local args = arg or {...}
local i = 1
while i <= #args do
  local a = args[i]
  local v = a:match("^%-%-shipped%-episodes=(.+)$")
  if v or a == "--shipped-episodes" then
    if not v then i = i + 1; v = args[i] end
    episodes = math.tointeger(tonumber(v))
    if not episodes or episodes < 1 then
      io.stderr:write("main.lua: --shipped-episodes must be a positive integer (got " .. tostring(v) .. ")\n")
      os.exit(2)
    end
  elseif a == "--no-shipped" then
    shipped = false
  else
    rest[#rest + 1] = a
  end
  i = i + 1
end

-- Runs another shipped script with its own arguments (scripts read the global `arg`).
local function run(script, argv)
  local chunk = assert(loadfile(iwm.root .. "/scripts/" .. script))
  local saved = arg
  arg = argv
  local res = table.pack(pcall(chunk, table.unpack(argv)))
  arg = saved
  if not res[1] then error(res[2], 0) end
  return table.unpack(res, 2, res.n)
end

local model = iwm.root .. "/models/specialist-00001"
if shipped then
  local f = io.open(model .. "/agent.json", "r")
  if f then
    f:close()
    print(string.format("\n== 1. the shipped specialist (%s), %d episodes from the hardest reset ==",
                        model, episodes))
    local recipe_json = iwm.json.read(model .. "/recipe.json")
    if recipe_json.evaluation then
      print(string.format("   trained by: %s\n   (seed %s, %d env steps, %.0f min; its own evaluation: %.0f%% of %d episodes)",
                          recipe_json.command or "?", tostring(recipe_json.seed), recipe_json.env_steps or 0,
                          (recipe_json.wall_s or 0) / 60, 100 * recipe_json.evaluation.success_rate,
                          recipe_json.evaluation.episodes))
    end
    os.execute("mkdir -p out/main/shipped")
    run("evaluate.lua", {"--checkpoint", model, "--ids", "00001", "--episodes", tostring(episodes),
                         "--video", "out/main/shipped/episode.avi", "--out", "out/main/shipped"})
  else
    print("\n(no shipped specialist in " .. model .. ": skipping part 1)")
  end
end
print("\n== 2. a short specialist run of your own ==")
return run("specialist.lua", rest)
