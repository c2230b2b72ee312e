-- A video of one evaluation episode: the wrist depth image beside the external view that
-- follows the socket (evaluate.lua --video, the main job's shipped-specialist episode).
--   local video = require("iwm.video")
--   video.record_episode{agent=, assembly=, path=, camera=, image_size=, seed=, scene=,
--                        noise=, fps=}   one episode of agent on assembly (iwm.assets or
--                                        iwm.sim) from the hardest reset, written to path;
--                                        camera: a mount or "none" -> {success=, steps=, frames=}
local train = require("iwm.train")

local video = {}

function video.record_episode(o)
  iwm.check_options(o, {agent = "userdata", assembly = "userdata", path = "string", camera = "string?",
                        image_size = "integer?", seed = "integer?", scene = "userdata?",
                        noise = "boolean?", fps = "number?"}, "video.record_episode")
  local camera = (o.camera and o.camera ~= "none") and o.camera or false
  local pool, layout = train.pool{assemblies = {o.assembly}, envs_per_assembly = 1, seed = o.seed or 1,
                                  camera = camera, image_size = o.image_size, noise = o.noise,
                                  scene = o.scene}
  local env = pool:env(1)
  local spec = env:reset_spec()
  env:set_reset{disp_min = spec.hardest, disp_max = spec.hardest}
  local prop = pool:reset()
  local wrist = layout.camera or iwm.render.camera{mount = "default"}
  local ext = iwm.render.camera{mount = "external"}
  local rec = iwm.render.recorder{path = o.path, fps = o.fps or 30, min = 0.03, max = 0.30,
                                  external_camera = ext}
  local success, steps, first = false, 0, true
  rec:add(layout.camera and pool:depth_image(1) or wrist:render(env), env:render_external(ext))
  while true do
    local a = o.agent:act(train.observe(pool, layout, prop), {eval = true, first = {first}})
    first = false
    -- Record the last frame of the episode before the pool's auto-reset replaces the scene.
    local next_prop, terms = pool:step(a)
    steps = steps + 1
    success = success or terms.success_any[1] == true
    if terms.done[1] == true then break end
    rec:add(layout.camera and pool:depth_image(1) or wrist:render(env), env:render_external(ext))
    prop = next_prop
  end
  return {success = success, steps = steps, frames = rec:close()}
end

return video
