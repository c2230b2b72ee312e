-- Reward compositions over the simulator's per-step terms (no weights live in C++).
-- The default follows the paper and AutoMate (insertion-env.md section 5):
--   r = s(p) * (w_dist * r_dist + w_imit * r_imit) + w_succ * success
-- with r_dist = -log(max(distance, floor)) (AutoMate's SDF term: distance is the mean
-- distance of plug sample points to the plug at its goal pose, metres), r_imit the
-- imitation term in [0, ~1.14], and the penetration scaling s(p) = 1 - tanh(p / p0) for a
-- maximum penetration depth p <= p_max; above p_max the step keeps the previous step's
-- reward (AutoMate's filter) and the episode is flagged so it does not count as a success.
--   local reward = require("iwm.reward")
--   reward.composite{distance=, imitation=, success=, floor_m=, p0_m=, pmax_m=}
--                               -> fn(terms, i, prev) returning the reward of env i and
--                               whether the step was filtered (terms: pool:step's per-env
--                               arrays sdf_dist, max_penetration, imitation, success)
--   reward.penetration_scale(p, p0)   1 - tanh(p / p0)
--   reward.from_spec(spec)       a run's --reward ("", weights, a function or a file) -> fn
local reward = {}

function reward.penetration_scale(p, p0)
  if p <= 0 then return 1 end
  return 1 - math.tanh(p / p0)
end

function reward.composite(o)
  iwm.check_options(o, {distance = "number?", imitation = "number?", success = "number?",
                        floor_m = "number?", p0_m = "number?", pmax_m = "number?"},
                    "reward.composite")
  local w_dist = o.distance or 1
  local w_imit = o.imitation or 1
  local w_succ = o.success or 10
  local floor = o.floor_m or 1e-4
  local p0 = o.p0_m or 0.001
  local pmax = o.pmax_m or 0.001
  if floor <= 0 or p0 <= 0 or pmax < 0 then
    error("reward.composite: floor_m and p0_m must be > 0, pmax_m >= 0", 2)
  end
  return function(terms, i, prev)
    local p = terms.max_penetration and terms.max_penetration[i] or 0
    if p > pmax then return prev or 0, true end
    local d = terms.sdf_dist[i]
    if d ~= d then error("reward: distance of env " .. i .. " is NaN", 2) end
    local r = w_dist * -math.log(math.max(d, floor))
    if terms.imitation then r = r + w_imit * terms.imitation[i] end
    r = reward.penetration_scale(p, p0) * r
    local s = terms.success and terms.success[i]
    if s == true or (type(s) == "number" and s > 0) then r = r + w_succ end
    return r, false
  end
end

-- The reward of a run (--reward): "" the paper's (reward.composite{}); a table of
-- reward.composite's weights, "{success=20, imitation=0}"; a Lua function of pool:step's
-- per-step terms (iwm.sim.terms), "function(terms, i, prev) return -terms.keypoint_dist[i] end",
-- that returns env i's reward (prev: its reward of the step before); or the path of a Lua
-- file that returns either. -> fn(terms, i, prev)
function reward.from_spec(spec)
  if spec == nil or spec == "" then return reward.composite{} end
  if type(spec) ~= "string" then
    error("--reward: expected a string (got " .. type(spec) .. ")", 0)
  end
  local env = setmetatable({}, {__index = _G})
  local chunk, err
  if spec:match("^%s*{") or spec:match("^%s*function") then
    chunk, err = load("return " .. spec, "=--reward", "t", env)
  else
    chunk, err = loadfile(spec, "t", env)
    if not chunk then err = "cannot load the reward file '" .. spec .. "' (" .. err .. ")" end
  end
  if not chunk then error("--reward: " .. err, 0) end
  local ok, v = pcall(chunk)
  if not ok then error("--reward: " .. tostring(v), 0) end
  if type(v) == "table" then
    local made, fn = pcall(reward.composite, v)
    if not made then error("--reward: " .. tostring(fn), 0) end
    return fn
  end
  if type(v) ~= "function" then
    error("--reward: expected a table of weights (distance, imitation, success, floor_m, p0_m, " ..
          "pmax_m) or a function(terms, i, prev) (got " .. type(v) .. ")", 0)
  end
  return function(terms, i, prev)
    local r = v(terms, i, prev)
    if math.type(r) == nil or r ~= r or r == math.huge or r == -math.huge then
      error(string.format("--reward: the function returned %s for env %d (expected a finite number)",
                          tostring(r), i), 0)
    end
    return r
  end
end

return reward
