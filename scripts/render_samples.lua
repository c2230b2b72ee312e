-- Sample depth images of both wrist mounts, with and without sensor noise, plus the
-- external view, on the insertion-like demo scene (no simulator needed).
--   iwm scripts/render_samples.lua [out_dir] [--video]
-- Writes <out_dir>/render_{default,alt}{,_noise}.png (colour-mapped 0.03-0.30 m, 2x),
-- render_{default,alt}_shaded.png, render_external.png and, with --video,
-- render_episode.avi (a plug descending into the socket: wrist depth beside the external view).
local R = iwm.render
local out = "docs/images"
local video = false
for _, a in ipairs(arg) do
  if a == "--video" then video = true else out = a end
end
os.execute("mkdir -p '" .. out .. "'")

local scene, hand = R.demo_scene{detail = 2}
print(string.format("demo scene: %d objects, %d triangles", #scene, scene:triangles()))
local view = {min = 0.03, max = 0.30, scale = 2}
for _, mount in ipairs({"default", "alt"}) do
  local cam = R.camera{mount = mount}
  local img = cam:render(scene, hand)
  local st = img:stats()
  print(string.format("%-8s %s  valid %d/%d, depth %.3f..%.3f m", mount, tostring(cam),
                      st.valid, #img, st.min, st.max))
  R.save_color_png(img, out .. "/render_" .. mount .. ".png", view)
  R.save_color_png(img, out .. "/render_" .. mount .. "_shaded.png",
                   {shade = true, camera = cam, scale = 2})
  local noisy = R.camera{mount = mount, noise = true, seed = 1}
  local n = noisy:render(scene, hand)
  print(string.format("%-8s with noise: valid %d/%d", mount, n:stats().valid, #n))
  R.save_color_png(n, out .. "/render_" .. mount .. "_noise.png", view)
end
local ext = R.camera{mount = "external"}
R.save_color_png(ext:render(scene), out .. "/render_external.png", {shade = true, camera = ext})

if video then
  local cam = R.camera{mount = "default", noise = true, seed = 2}
  local path = out .. "/render_episode.avi"
  local rec = R.recorder{path = path, fps = 30, min = 0.03, max = 0.30, external_camera = ext}
  -- Lower hand, fingers and plug together by 2.5 cm over 60 frames.
  local base = {}
  for i = 1, #scene do base[i] = scene:pose(i) end
  for f = 0, 59 do
    local dz = -0.025 * f / 59
    for i = 3, 6 do
      local p = base[i]
      scene:set_pose(i, {p = {p.p[1], p.p[2], p.p[3] + dz}, q = p.q})
    end
    local h = {p = {hand.p[1], hand.p[2], hand.p[3] + dz}, q = hand.q}
    rec:add(cam:render(scene, h), ext:render(scene))
  end
  print(string.format("%s: %d frames", path, rec:close()))
end
