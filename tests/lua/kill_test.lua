-- timeout: 300
-- Issue 18.1: a training run killed with SIGKILL at random moments, 20 times (half of them
-- while a checkpoint is being written), each time resumed by the next sitting. Every
-- checkpoint left behind must load whole: the Lua step equals the agent's env steps, the
-- step never goes back, no temporary survives a load, and the logs of the finished run
-- read as one run (episodes numbered 1..N, env steps non-decreasing). Every resume is
-- exact (the checkpoints fall on episode boundaries), so the killed run ends with the
-- weights, optimiser state and buffer of one uninterrupted run, byte for byte. Kill points are
-- taken relative to the sitting's progress (its first new checkpoint, or a commit under
-- way), not to its start, so a slow, shared machine moves them but does not defeat them.
local T = require("iwm.test")
local train = require("iwm.train")

if not (iwm.sim and iwm.agent) then
  T.case("kill test", function() T.skip("built without sim or agent") end)
  return T.run()
end

local child = iwm.root .. "/tests/lua/kill_child.lua"

local function sh(cmd)
  local f = io.popen(cmd)
  local s = f:read("a")
  f:close()
  return s
end

local function entries(dir)
  local t = {}
  for name in sh("ls -A '" .. dir .. "' 2>/dev/null"):gmatch("[^\n]+") do t[#t + 1] = name end
  return t
end

-- Starts a sitting in the background -> its pid.
local function start(out, steps)
  local cmd = string.format("'%s' '%s' '%s' %d >> '%s/sittings.log' 2>&1 & echo $!", arg[-1],
                            child, out, steps, out)
  return math.tointeger(tonumber(sh(cmd)))
end

local function alive(pid) return os.execute("kill -0 " .. pid .. " 2>/dev/null") == true end

local function wait_gone(pid, timeout_s)
  local t0 = os.time()
  while os.time() - t0 <= (timeout_s or 10) do
    if not alive(pid) then return end
    os.execute("sleep 0.02")
  end
  error("sitting " .. pid .. " did not end")
end

-- The step of the checkpoint in dir now (nil: none, or not readable).
local function checkpoint_step(dir)
  local ok, st = pcall(iwm.json.read, dir .. "/lua_state.json")
  return ok and type(st) == "table" and st.step or nil
end

-- Polls until a sitting has written a checkpoint past `step`; false if it ended or 120 s passed.
local function wait_checkpoint_past(dir, step, pid)
  local t0 = os.time()
  while os.time() - t0 <= 120 do
    if (checkpoint_step(dir) or -1) > step then return true end
    if not alive(pid) then return false end
    os.execute("sleep 0.02")
  end
  return false
end

T.case("killed 20 times, every resume continues from a whole checkpoint", function()
  local out = T.tmpdir()
  os.execute("mkdir -p '" .. out .. "'")
  math.randomseed(18)
  local ckpt = out .. "/checkpoint"
  local last, in_commit, loaded = 0, 0, 0
  for k = 1, 20 do
    local pid = start(out, 100000)
    if k % 2 == 0 then
      -- Kill inside a commit: wait (up to 120 s) for the new version's folder, then a few ms.
      os.execute(string.format("i=0; while [ $i -lt 24000 ] && ! ls -d '%s'/checkpoint.tmp-* " ..
                               ">/dev/null 2>&1; do sleep 0.005; i=$((i+1)); done; sleep 0.0%d",
                               out, math.random(0, 4)))
    else
      -- Kill at a random moment after the sitting's first new checkpoint: training, logging,
      -- or writing the next checkpoint.
      T.ok(wait_checkpoint_past(ckpt, last, pid),
           "sitting " .. k .. " wrote no checkpoint past step " .. last .. " within 120 s")
      os.execute(string.format("sleep %.2f", 1.5 * math.random()))
    end
    os.execute("kill -9 " .. pid .. " 2>/dev/null")
    wait_gone(pid)
    for _, e in ipairs(entries(out)) do
      if e:find("^checkpoint%.tmp%-") then in_commit = in_commit + 1 end
    end
    local ok, agent, step = pcall(train.resume, ckpt)
    T.ok(ok, "sitting " .. k .. ": " .. tostring(agent))  -- sitting 1 always completes one
    loaded = loaded + 1
    T.eq(step, agent:info().env_steps, "sitting " .. k .. ": the Lua step is the agent's")
    T.ok(step >= last, string.format("sitting %d: step %d went back from %d", k, step, last))
    if k % 2 == 1 then
      T.ok(step > last, string.format("sitting %d: resumed at %d, not past %d", k, step, last))
    end
    last = step
    agent:close()
    for _, e in ipairs(entries(out)) do
      T.ok(not e:find("^checkpoint%."), "sitting " .. k .. ": " .. e .. " left after a load")
    end
  end
  print(string.format("kill test: %d kills, %d inside a checkpoint commit, %d checkpoints loaded, "
                      .. "last step %d", 20, in_commit, loaded, last))
  T.ok(in_commit >= 5, "at least half the commit kills fell inside a commit (got " .. in_commit .. ")")
  T.ok(last > 0, "the run made progress across sittings")
  -- A last sitting to a nearby end finishes cleanly, and its logs read as one run.
  local target = last + 32
  local pid = start(out, target)
  wait_gone(pid, 120)
  local agent, step = train.resume(ckpt)
  T.eq(step, target)
  T.eq(agent:info().env_steps, target)
  local rows = require("iwm.plot").read_csv(out .. "/episodes.csv").rows
  for i, r in ipairs(rows) do
    T.eq(tonumber(r.episode), i, "episodes numbered without gaps or repeats")
    if i > 1 then T.ok(tonumber(r.env_step) >= tonumber(rows[i - 1].env_step), "env steps in order") end
  end
  local tr = require("iwm.plot").read_csv(out .. "/train.csv").rows
  for i = 2, #tr do
    T.ok(tonumber(tr[i].env_step) > tonumber(tr[i - 1].env_step), "train.csv rows in order")
  end
  -- The same run in one sitting ends in the same state.
  local one = T.tmpdir()
  os.execute("mkdir -p '" .. one .. "'")
  wait_gone(start(one, target), 300)
  for _, f in ipairs({"model.safetensors", "train_state.safetensors"}) do
    T.ok(sh("cmp '" .. ckpt .. "/" .. f .. "' '" .. one .. "/checkpoint/" .. f .. "' && echo same") == "same\n",
         f .. " after 21 sittings differs from the uninterrupted run's")
  end
  T.eq(sh("cut -d, -f1-8 '" .. out .. "/episodes.csv'"), sh("cut -d, -f1-8 '" .. one .. "/episodes.csv'"),
       "the episodes of the killed run are the uninterrupted run's")
end)

T.run()
