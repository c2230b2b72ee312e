-- A training run's checkpoint: the agent's complete state (agent:save) and the Lua loop's
-- beside it (lua_state.json in the same commit). train.checkpoint and train.resume are these
-- (their documentation: lua/iwm/train.lua).
local curriculum_lib = require("iwm.curriculum")

local train_state = {}

function train_state.rank()
  if iwm.dist then return iwm.dist.rank(), iwm.dist.size() end
  return 0, 1
end

-- The checkpoint directory of this rank: dir for rank 0, dir.rank<r> for the others.
local function rank_dir(dir)
  local rank = train_state.rank()
  return rank == 0 and dir or string.format("%s.rank%d", dir, rank)
end

-- Checkpoint: the agent's complete state and the Lua side (step, curricula, wall-clock, and
-- the agent's counters at the save) in one commit of the folder (agent:save's files): a kill
-- at any moment leaves the previous checkpoint or this one, whole.
function train_state.checkpoint(dir, agent, state)
  dir = rank_dir(dir)
  local cur = {}
  for id, c in pairs(state.curricula or {}) do cur[id] = c:state() end
  local info = agent:info()
  local lua_state = {step = state.step, curricula = cur, wall_s = state.wall_s,
                     agent_env_steps = info.env_steps, agent_updates = info.updates,
                     meta = state.meta, observation = state.observation, loop = state.loop}
  agent:save(dir, {files = {["lua_state.json"] = iwm.json.encode(lua_state, 2)}})
end

-- -> agent, step, curricula, wall-clock seconds the run had spent at the checkpoint, the
-- scene's observation options it was saved with (nil if not recorded), and train.run's loop
-- state (nil if not recorded). The Lua state must belong to the agent state beside it (same
-- counters), else a named error.
function train_state.resume(dir)
  dir = rank_dir(dir)
  local agent = iwm.agent.load(dir)
  local path = dir .. "/lua_state.json"
  local st = iwm.json.read(path)
  local function bad(key, what, got)
    error(string.format("train.resume: '%s' key '%s' %s (got %s)", path, key, what, tostring(got)), 0)
  end
  if type(st) ~= "table" then bad("(top)", "must be an object", type(st)) end
  if math.type(st.step) ~= "integer" or st.step < 0 then bad("step", "must be an integer >= 0", st.step) end
  if st.wall_s ~= nil and (type(st.wall_s) ~= "number" or st.wall_s ~= st.wall_s or st.wall_s < 0) then
    bad("wall_s", "must be a number >= 0", st.wall_s)
  end
  if st.curricula ~= nil and type(st.curricula) ~= "table" then bad("curricula", "must be an object", st.curricula) end
  if st.meta ~= nil and type(st.meta) ~= "table" then bad("meta", "must be an object", st.meta) end
  if st.observation ~= nil and type(st.observation) ~= "table" then
    bad("observation", "must be an object", st.observation)
  end
  if st.loop ~= nil then
    local l = st.loop
    if type(l) ~= "table" then bad("loop", "must be an object", l) end
    if type(l.exact) ~= "boolean" then bad("loop.exact", "must be true or false", l.exact) end
    if l.exact then
      if type(l.envs) ~= "table" or #l.envs == 0 then bad("loop.envs", "must be a list of reset records", l.envs) end
      if type(l.successes_recent) ~= "table" then bad("loop.successes_recent", "must be a list", l.successes_recent) end
      if type(l.stats) ~= "table" then bad("loop.stats", "must be a list", l.stats) end
      if type(l.ranges) ~= "table" or #l.ranges ~= #l.envs then
        bad("loop.ranges", "must be a list of reset ranges, one per env record", l.ranges)
      end
      if l.last_eval ~= nil and type(l.last_eval) ~= "number" then bad("loop.last_eval", "must be a number", l.last_eval) end
    end
  end
  local info = agent:info()
  if st.agent_env_steps ~= nil and (st.agent_env_steps ~= info.env_steps or st.agent_updates ~= info.updates) then
    error(string.format("train.resume: '%s' belongs to an agent at %s env steps and %s updates, but "
                        .. "'%s/agent.json' holds %d and %d (the Lua state and the agent state are "
                        .. "from different saves)", path, tostring(st.agent_env_steps),
                        tostring(st.agent_updates), dir, info.env_steps, info.updates), 0)
  end
  local cur = {}
  for id, t in pairs(st.curricula or {}) do cur[id] = curriculum_lib.from_state(t) end
  return agent, st.step, cur, st.wall_s or 0, st.meta, st.observation, st.loop
end

return train_state
