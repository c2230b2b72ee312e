<!-- The MuJoCo twin of our insertion scene, for the side-by-side benchmark
     (tests/bench/sim_mujoco_bench.cpp, docs/sim.md "MuJoCo comparison"). Written by the project.
     Arm: the kinematics and inertias of models/franka_panda/panda.urdf (joint origins, axes,
     limits, masses, centres of mass, full inertia tensors); the fingers welded at half the
     plug width as in our scene (the benchmark sets their offsets); no robot collisions (ours:
     only the plug touches the socket and the table). Peg and socket: our generated "square"
     assembly (20 mm plug, 0.5 mm clearance, 15 mm pocket, 5 mm floor, 6 mm wall) built from
     boxes, in the assembled frame (socket base at z = 0, the plug modelled inserted). The
     benchmark places the socket, the plug and the arm at the state our env's reset produced,
     sets the weld's relative pose to the grasp, and applies the same impedance law at every
     substep. Gravity is compensated for the robot bodies by the benchmark (xfrc_applied), as
     Simbody's robot bodies have no gravity in our scene. Units SI, angles radians. -->
<mujoco model="insertionwm_panda_square_peg">
  <compiler angle="radian" autolimits="true"/>
  <!-- 60 Hz control, 10 substeps of 1/600 s (ours: CPodes capped at 2 ms, ~12 steps). -->
  <option timestep="0.0016666666666666668" gravity="0 0 -9.81" integrator="Euler"
          cone="pyramidal" solver="Newton" iterations="50" tolerance="1e-10"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>
    <joint damping="0" armature="0"/>
  </default>
  <worldbody>
    <geom name="table" type="plane" size="1 1 0.01" contype="1" conaffinity="1" friction="0.3"/>
    <body name="panda_link0">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <body name="panda_link1" pos="0 0 0.333">
        <joint name="panda_joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684"
                  fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <body name="panda_link2" euler="-1.5707963267948966 0 0">
          <joint name="panda_joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926"
                    fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <body name="panda_link3" pos="0 -0.316 0" euler="1.5707963267948966 0 0">
            <joint name="panda_joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604"
                      fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <body name="panda_link4" pos="0.0825 0 0" euler="1.5707963267948966 0 0">
              <joint name="panda_joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895"
                        fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <body name="panda_link5" pos="-0.0825 0.384 0" euler="-1.5707963267948966 0 0">
                <joint name="panda_joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946"
                          fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <body name="panda_link6" euler="1.5707963267948966 0 0">
                  <joint name="panda_joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555"
                            fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <body name="panda_link7" pos="0.088 0 0" euler="1.5707963267948966 0 0">
                    <joint name="panda_joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522"
                              fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <body name="panda_hand" pos="0 0 0.107" euler="0 0 -0.7853981633974483">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom type="cylinder" pos="0 0 0.01" size="0.04 0.01"/>
                      <geom type="box" pos="0 0 0.0392" size="0.03 0.1 0.0192"/>
                      <site name="fingertip" pos="0 0 0.1034"/>
                      <body name="panda_leftfinger" pos="0 0.01 0.0584">
                        <inertial pos="0 0.0114 0.0231" mass="0.0297"
                                  fullinertia="7.552e-06 7.159e-06 2.352e-06 0 0 1.043e-06"/>
                        <geom type="box" pos="0 0.0155 0.027" size="0.0105 0.013 0.027"/>
                      </body>
                      <body name="panda_rightfinger" pos="0 -0.01 0.0584">
                        <!-- URDF: the left finger's tensor turned by pi about z (iyz changes sign) -->
                        <inertial pos="0 0.0114 0.0231" mass="0.0297"
                                  fullinertia="7.552e-06 7.159e-06 2.352e-06 0 0 -1.043e-06"/>
                        <geom type="box" pos="0 -0.0155 0.027" size="0.0105 0.013 0.027"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <!-- Socket: floor slab and four walls around a 21 mm square pocket (0.5 mm per side). -->
    <body name="socket" pos="0.5 0 0.1435">
      <geom name="socket_floor" type="box" pos="0 0 0.0025" size="0.0165 0.0165 0.0025"
            contype="2" conaffinity="1" friction="0.5"/>
      <geom name="socket_wall_px" type="box" pos="0.0135 0 0.0125" size="0.003 0.0165 0.0075"
            contype="2" conaffinity="1" friction="0.5"/>
      <geom name="socket_wall_nx" type="box" pos="-0.0135 0 0.0125" size="0.003 0.0165 0.0075"
            contype="2" conaffinity="1" friction="0.5"/>
      <geom name="socket_wall_py" type="box" pos="0 0.0135 0.0125" size="0.0105 0.003 0.0075"
            contype="2" conaffinity="1" friction="0.5"/>
      <geom name="socket_wall_ny" type="box" pos="0 -0.0135 0.0125" size="0.0105 0.003 0.0075"
            contype="2" conaffinity="1" friction="0.5"/>
    </body>
    <!-- Plug: 20 x 20 x 30 mm, density 8000 (ours), its frame the assembled frame. -->
    <body name="plug" pos="0.5 0 0.3">
      <freejoint name="plug_free"/>
      <geom name="plug_box" type="box" pos="0 0 0.02" size="0.01 0.01 0.015" density="8000"
            contype="1" conaffinity="2" friction="0.5"/>
    </body>
  </worldbody>
  <equality>
    <!-- The grasp bushing: hand holds the plug (relpose set by the benchmark from the grasp). -->
    <weld name="grasp" body1="panda_hand" body2="plug" solref="0.005 1"/>
  </equality>
</mujoco>
