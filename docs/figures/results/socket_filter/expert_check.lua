-- A scripted expert (oracle: true poses; observed: the observation) on one AutoMate assembly
-- from the hardest reset, ENVS envs x EPISODES episodes each: how many insert. From the root:
--   build/iwm docs/figures/results/socket_filter/expert_check.lua none|mean|table observed|oracle ID ENVS EPISODES
local recipe = require("iwm.recipe")
local train = require("iwm.train")
local oracle = require("iwm.oracle")
local filter, kind, id = arg[1], arg[2], arg[3]
local envs, per = tonumber(arg[4] or 4), tonumber(arg[5] or 4)
local scene = recipe.scene(nil, filter)
local set = recipe.assemblies{automate = "../shared/assets/automate", ids = {id}}
local pool = train.pool{assemblies = set, envs_per_assembly = envs, seed = 1, scene = scene}
for i = 1, envs do
  local spec = pool:env(i):reset_spec()
  pool:env(i):set_reset{disp_min = spec.hardest, disp_max = spec.hardest}
end
pool:reset()
local done_eps, succ = 0, 0
local left = {}
for i = 1, envs do left[i] = per end
local t0 = iwm.clock()
while done_eps < envs * per do
  local a = kind == "oracle" and oracle.actions(pool) or oracle.observed_actions(pool)
  local _, terms = pool:step(a)
  for i = 1, envs do
    if terms.done[i] and left[i] > 0 then
      left[i] = left[i] - 1
      done_eps = done_eps + 1
      if terms.success_any[i] then succ = succ + 1 end
    end
  end
end
print(string.format("%s expert, socket_filter %s, %s: %d of %d inserted (%.0f s)", kind, filter, id,
                    succ, done_eps, iwm.clock() - t0))
