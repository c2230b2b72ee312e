-- The observed goal (obs 22..24 + the fingertip, obs 8..10) over steps 50..100 of one episode
-- from the hardest reset holding still (zero actions): its std per axis and its mean minus the
-- true goal fingertip position. From the repository root (AutoMate set in ../shared):
--   build/iwm docs/figures/results/socket_filter/goal_spread.lua none|mean|table ID...
local recipe = require("iwm.recipe")
local train = require("iwm.train")
local scene = recipe.scene(nil, arg[1])
for i = 2, #arg do
  local id = arg[i]
  local set = recipe.assemblies{automate = "../shared/assets/automate", ids = {id}}
  local pool = train.pool{assemblies = set, envs_per_assembly = 1, seed = 3, scene = scene}
  local obs = pool:reset()
  local st = pool:env(1):state()
  local lever = 0
  for k = 1, 3 do lever = lever + (st.goal_fingertip.p[k] - st.socket.p[k]) ^ 2 end
  local rows = {}
  for t = 1, 100 do
    obs = pool:step({0, 0, 0, 0, 0, 0})
    if t >= 50 then
      local g = {}
      for k = 1, 3 do g[k] = obs[21 + k] + obs[7 + k] end
      rows[#rows + 1] = g
    end
  end
  st = pool:env(1):state()
  local out = {}
  for k = 1, 3 do
    local m, s = 0, 0
    for _, g in ipairs(rows) do m = m + g[k] end
    m = m / #rows
    for _, g in ipairs(rows) do s = s + (g[k] - m) ^ 2 end
    out[#out + 1] = string.format("axis %d: std %.2f mm, mean-true %.2f mm", k,
                                  1e3 * math.sqrt(s / (#rows - 1)), 1e3 * (m - st.goal_fingertip.p[k]))
  end
  print(string.format("%s: lever |goal_fingertip - socket| %.1f mm, disassembly %.1f mm; %s", id,
                      1e3 * math.sqrt(lever), 1e3 * st.disassembly_dist,
                      table.concat(out, "; ")))
end
