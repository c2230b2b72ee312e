-- A scripted insertion controller that knows the true socket pose (env:state()): it aligns
-- the plug above the hole, then descends compliantly through the impedance controller.
-- Used to validate the scene (tests/lua/sim_oracle_test.lua) and as a baseline.
--   local oracle = require("iwm.oracle")
--   local a = oracle.action(env:state(), {pos_scale = 0.01, rot_scale = 0.01})  -- 6 numbers
--   local actions = oracle.actions(pool)       -- flat #envs * 6, for pool:step
--   oracle.observed_action(obs, nominal_q)     -- the same strategy from the agent's noisy
--   oracle.observed_actions(pool)              -- observation only (a clonable expert)
-- Options (M.defaults): pos_scale, rot_scale, align_tol, hover, descend, align.
local M = {}

local function qmul(a, b)  -- (x, y, z, w)
  return {
    a[4] * b[1] + a[1] * b[4] + a[2] * b[3] - a[3] * b[2],
    a[4] * b[2] - a[1] * b[3] + a[2] * b[4] + a[3] * b[1],
    a[4] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[4],
    a[4] * b[4] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
  }
end

local function qconj(q) return {-q[1], -q[2], -q[3], q[4]} end

-- Axis-angle vector of a unit quaternion, shortest path.
local function axis_angle(q)
  local x, y, z, w = q[1], q[2], q[3], q[4]
  if w < 0 then x, y, z, w = -x, -y, -z, -w end
  local s = math.sqrt(x * x + y * y + z * z)
  if s < 1e-12 then return {2 * x, 2 * y, 2 * z} end
  local angle = 2 * math.atan(s, w)
  return {x / s * angle, y / s * angle, z / s * angle}
end
M.axis_angle, M.qmul, M.qconj = axis_angle, qmul, qconj

local function clip(v) return math.max(-1, math.min(1, v)) end

M.defaults = {
  pos_scale = 0.01, rot_scale = 0.01,
  align_tol = 0.0007,     -- m: lateral error below which the plug may descend
  hover = 0.004,          -- m above the separation height while aligning
  descend = 0.006,        -- m per step while descending (a compliant push)
  align = "fingertip",    -- what is aligned over the hole: "fingertip" (its goal pose) or
                          -- "plug" (the plug's own axis: also corrects a slip in the grasp)
}

function M.action(s, opts)
  local o = setmetatable(opts or {}, {__index = M.defaults})
  local tip, goal = s.fingertip, s.goal_fingertip
  local e = {goal.p[1] - tip.p[1], goal.p[2] - tip.p[2], goal.p[3] - tip.p[3]}
  if o.align == "plug" then
    e[1], e[2] = s.goal_plug.p[1] - s.plug.p[1], s.goal_plug.p[2] - s.plug.p[2]
  else
    assert(o.align == "fingertip", "oracle: align must be 'fingertip' or 'plug' (got " .. tostring(o.align) .. ")")
  end
  local lateral = math.sqrt(e[1] ^ 2 + e[2] ^ 2)
  local dd, h = s.disassembly_dist, s.height
  local dz
  if lateral > o.align_tol and h > dd - 0.002 then
    dz = math.max(0, (dd + o.hover) - h)      -- stay (or rise) above the socket while aligning
  else
    dz = math.max(e[3], -o.descend)
  end
  local r = axis_angle(qmul(goal.q, qconj(tip.q)))
  return {clip(e[1] / o.pos_scale), clip(e[2] / o.pos_scale), clip(dz / o.pos_scale),
          clip(r[1] / o.rot_scale), clip(r[2] / o.rot_scale), clip(r[3] / o.rot_scale)}
end

function M.actions(pool, opts)
  local out = {}
  for i = 1, pool:size() do
    local a = M.action(pool:env(i):state(), opts)
    for k = 1, 6 do out[#out + 1] = a[k] end
  end
  return out
end

-- Rotates vector v by unit quaternion q (x, y, z, w).
local function qrot(q, v)
  local p = qmul(qmul(q, {v[1], v[2], v[3], 0}), qconj(q))
  return {p[1], p[2], p[3]}
end

M.observed_defaults = {
  pos_scale = 0.01, rot_scale = 0.01,
  align_tol = 0.002,      -- m: noisy lateral error below which the plug descends
  descend = 0.006,        -- m per step while descending
}

-- The same strategy from what the agent observes (a 24-value observation with the scene's
-- default "relative" rotation): the noisy goal - fingertip offset (obs 22..24) and the
-- fingertip's rotation relative to its nominal orientation (obs 11..14). nominal_q is that
-- nominal orientation (x, y, z, w): a constant of the assembly's grasp, not a measurement.
-- Its actions are a function of the observation, so a policy can clone them exactly.
function M.observed_action(obs, nominal_q, opts)
  local o = setmetatable(opts or {}, {__index = M.observed_defaults})
  local g = {obs[22], obs[23], obs[24]}
  local lateral = math.sqrt(g[1] ^ 2 + g[2] ^ 2)
  local dz = lateral > o.align_tol and 0 or math.max(g[3], -o.descend)
  -- World-frame rotation taking the fingertip back to nominal: nominal * rel^-1 * nominal^-1.
  local rel = {obs[11], obs[12], obs[13], obs[14]}
  local back = axis_angle(qconj(rel))
  local r = qrot(nominal_q, back)
  return {clip(g[1] / o.pos_scale), clip(g[2] / o.pos_scale), clip(dz / o.pos_scale),
          clip(r[1] / o.rot_scale), clip(r[2] / o.rot_scale), clip(r[3] / o.rot_scale)}
end

-- observed_action for every env of a pool, from its last observations (pool:obs()).
function M.observed_actions(pool, opts)
  local obs = pool:obs()
  local out = {}
  for i = 1, pool:size() do
    local row = table.move(obs, 24 * (i - 1) + 1, 24 * i, 1, {})
    local a = M.observed_action(row, pool:env(i):state().goal_fingertip.q, opts)
    for k = 1, 6 do out[#out + 1] = a[k] end
  end
  return out
end

return M
