-- Depth camera: sensor, image size, range, noise and the mounts on the hand.
-- Read by iwm.render.camera{} (engine/bind/bind_render.cpp); every key is checked, so a
-- misspelt key is an error naming it. Units: metres and degrees. See docs/render.md.
--
-- Frames. A mount is the camera pose X_HC in the hand frame H = panda_hand of the Franka
-- (z along the approach direction, towards the fingers; fingers open along y; the
-- fingertip centre is at z = 0.1034). The camera frame is the optical frame: +z looks
-- forward, +x is image right, +y image down. A mount is given either as
--   position + look_at (+ up: the hand-frame direction that should appear "up" in the image)
-- or as position + quat_xyzw.
return {
  -- Intel RealSense D435 depth imager, datasheet field of view 87 x 58 degrees (H x V).
  -- fit = "crop": square pixels, a centre crop keeping the 58 degree angle on both axes
  -- (fx = fy = 48 / tan(29 deg) = 86.6 px at 96x96); "stretch": 87 x 58 with
  -- non-square pixels.
  sensor = {name = "Intel RealSense D435 depth", hfov_deg = 87, vfov_deg = 58, fit = "crop"},
  width = 96,
  height = 96,
  -- Valid range. Depth outside it, and pixels with no surface, read invalid_depth.
  -- (A real D435 sees nothing nearer than about 0.1-0.3 m depending on resolution; the
  -- simulated wrist camera keeps the paper's close view of plug and fingers.)
  near_m = 0.03,
  far_m = 1.0,
  invalid_depth = 0,
  -- Visual meshes with more triangles are decimated (vertex clustering) when added to a
  -- camera scene, so a whole insertion scene stays under about 10k triangles.
  max_triangles_per_mesh = 3000,

  -- Sensor noise used when a camera is made with noise = true; noise = {key = value}
  -- overrides single parameters (engine/render/noise.h documents the model).
  noise = {
    sigma_abs_m = 0.0,        -- Gaussian std at zero depth
    sigma_rel = 0.002,        -- plus 0.2% of the depth (0.4 mm at 0.2 m)
    edge_threshold_m = 0.01,  -- a depth jump larger than this is a discontinuity
    edge_dropout = 0.5,       -- probability a pixel at a discontinuity is missing
    grazing_angle_deg = 75,   -- incidence beyond this angle ...
    grazing_dropout = 0.5,    -- ... loses the pixel with this probability
    random_dropout = 0.0,     -- missing pixels anywhere
    quantum_m = 0.001,        -- D435 default depth unit (1 mm)
  },

  mounts = {
    -- Beside and behind the fingers, as a D435 on a wrist bracket: 10 cm out along the
    -- hand's +x axis, 7 cm below the flange, looking past the fingertips at the socket
    -- (10 cm below the flange axis point it aims at). The plug and the socket fill the
    -- middle of the image and the fingers only its top edge. (Until 2026-12-14 the mount was
    -- (0.08, 0, 0.04) looking at (0, 0, 0.17): the finger boxes then filled the top third.)
    default = {
      description = "beside and behind the fingers; sees the plug and the socket, fingers at the top edge",
      position = {0.10, 0.0, 0.07},
      look_at = {0.0, 0.0, 0.20},
      up = {0, 0, -1},
    },
    -- Low and close: a better view of the grasped plug, which then hides more of the socket
    -- (the paper's camera-placement ablation).
    alt = {
      description = "low and close to the fingertips; better view of the plug, more occlusion",
      position = {0.05, 0.0, 0.075},
      look_at = {0.0, 0.0, 0.12},
      up = {0, 0, -1},
    },
  },

  -- The third-person view for videos and contact sheets: a fixed camera in the world
  -- frame (z up, socket base at the origin).
  external = {
    position = {0.30, -0.30, 0.26},
    look_at = {0.0, 0.0, 0.03},
    up = {0, 0, 1},
    hfov_deg = 40,
    vfov_deg = 30,
    width = 320,
    height = 240,
    near_m = 0.05,
    far_m = 3.0,
  },
}
