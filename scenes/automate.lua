-- The insertion scene with AutoMate's original values (IsaacGymEnvs `automate` branch,
-- AutoMateBase/Env/TaskAssemble/TaskDisassemble.yaml; /work/shared/docs/insertion-env.md).
-- These are also the compiled-in defaults (engine/sim/scene_config.h); a scene file only needs
-- the values it changes. Units SI: m, s, kg, N, rad. World frame = robot base, z up.
-- Load with iwm.sim.scene("scenes/automate.lua"); unknown keys are errors.
return {
  name = "automate",
  timing = {
    control_dt = 1 / 60,       -- policy and target update period (AM-IGE: 60 Hz, decimation 1)
    episode_steps = 128,       -- AM-IGE max_episode_length
  },
  integrator = {
    kind = "cpodes",           -- cpodes | semi_explicit_euler2 | rk_merson
    accuracy = 1e-3,
    max_step = 2e-3,           -- always capped: no tunnelling (native-stack.md 10.3)
    restart = false,           -- restart at every target change (2.5x the force evaluations)
    max_steps_per_control = 5000,  -- stall guard: more step attempts end the episode (diverged)
    step_limit_diverges = false,   -- ours: true makes CPodes' mxstep in a control step end it too
  },
  robot = {
    urdf = "models/franka_panda/panda.urdf",
    ee_link = "panda_fingertip_centered",   -- controlled frame: 0.1034 m along the hand z
    hand_link = "panda_hand",
    q_reset = {0, 0, 0, -1.870, 0, 1.8675, 0.7854},   -- AM-IGE reset joints (IK seed)
    joint_stop_stiffness = 1e4,              -- N m/rad, URDF limits as stops
    joint_stop_dissipation = 1.0,
  },
  controller = {                -- tau = J^T (Kp e - Kd v) at the fingertip frame
    kp = {1000, 1000, 1000, 50, 50, 50},
    kd = {63.2, 63.2, 63.2, 1.41, 1.41, 1.41},
    torque_limit = 100,         -- N m (factory_control clamp)
    use_effort_limits = true,   -- also clamp at the URDF effort (87 / 12 N m)
    null_space = false,         -- AM-IGE configures task_space_nullspace but never applies it
    kp_null = 1.0, kd_null = 2.0,
    q_null = {0, 0, 0, -1.870, 0, 1.8675, 0.7854},
    plug_weight_feedforward = true,   -- ours: the hand carries the held plug's weight
  },
  actions = { pos_scale = 0.01, rot_scale = 0.01 },   -- m and rad per unit action
  table = { z = 0.0 },          -- table top plane (half-space below)
  socket = {
    x = 0.5, y = 0.0,           -- robot base + (0.5, 0)
    xy_range = 0.10,            -- +- uniform per axis
    z_offset = 0.1435,          -- socket_z_offset: the socket is not on the table top
    yaw_range = 0.0,            -- upright, no yaw in AM-IGE
  },
  reset = {
    plug_xy_noise = 0.02,       -- +- uniform, only when the plug is clear of the socket
    extra_height = 0.01,        -- hardest displacement = disassembly_dist + 1 cm
    settle_steps = 6,           -- control steps held still after placing (0.1 s)
    ik_damping = 0.1,           -- damped least squares lambda (AM-IL)
    ik_iterations = 200,
  },
  plug = { density = 8000, linear_damping = 0.5, angular_damping = 0.5 },
  grasp = {                     -- 6-DoF bushing hand <-> plug: (rx, ry, rz, x, y, z)
    enabled = true,
    stiffness = {20, 20, 20, 5000, 5000, 5000},
    damping = {0.03, 0.03, 0.03, 20, 20, 20},
  },
  contact = {                   -- SDF penalty contact, per plug sample point
    stiffness = 2000,           -- N/m
    dissipation = 2.0,          -- s/m (Hunt-Crossley)
    socket_friction = 0.5,      -- AM-IGE plug and socket
    table_friction = 0.3,
    friction_v_eps = 0.01,      -- m/s regularisation of Coulomb friction
  },
  noise = { socket_pos = 0.002, socket_rot = 0.0873 },  -- per step, uniform (+-2 mm, +-5 deg)
  -- The fingertip orientation in the observation: "relative" to its nominal inserted
  -- orientation (continuous: near identity all through the task), or "world" (AutoMate's
  -- world quaternion with w >= 0, which flips sign at the downward pose the task lives in).
  -- socket_filter: "none" gives the policy this step's noisy socket pose (AutoMate's);
  -- "mean" the running mean of the noisy samples since reset (ours, docs/sim.md).
  observation = { rotation = "relative", socket_filter = "none" },
  success = { keypoint_scale = 1.0, keypoint_thresh = 0.02, height_fraction = 1.0 },
  engage = { keypoint_thresh = 0.04, height_fraction = 1.0 },
  imitation = { window = 10, gamma = 0.01 },
  divergence = { max_speed = 5.0, max_penetration = 0.01 },
  demos = {                     -- AutoMateTaskDisassemble
    kp = {300, 300, 300, 50, 50, 50},
    kd = {34, 34, 34, 1.4, 1.4, 1.4},
    lift_factor = 3.0,          -- lift by 3 x disassembly distance
    lift_time = 1.0,            -- 60 steps
    random_pos = 0.05,          -- +- per axis around grasp + 5 cm z
    random_rot = 0.1745,        -- +- 10 deg per Euler angle
    random_time = 2.0,          -- 120 steps
  },
}
