<!--
  truck: the NeuroAnimator paper's truck (sec. 3.6): a rigid chassis on four wheels that
  drives, skids and turns on flat ground; tyre-ground friction from MuJoCo contacts.
  Rear-wheel drive (forward and reverse) and steerable front wheels. Two controls as in the
  paper: acceleration/deceleration (drive torque on the rear axle) and rate of turning
  (a velocity servo on the steering angle).
  Pinned parameters (benchmarks compare against these over time; do not edit):
  chassis 40 kg box 2.4 x 1.2 x 0.4 m, wheels 2 kg, radius 0.3 m (drawn as cylinders; they touch the ground as spheres, one
  contact point each, which rolls and grips like a tyre's contact patch at a third of the cost), wheelbase
  1.6 m, track 1.3 m; steering angle limited to +-0.5 rad, steering rate +-0.8 rad/s; drive
  torque +-20 N m on the rear axle (both rear wheels, one tendon); tyre friction 1.0;
  gravity 9.81 m/s^2, dt = 0.01 s, semi-implicit Euler; no sensors; elliptic friction cones:
  friction the same in every horizontal direction, so the physics itself does not depend on
  which way the body faces (MuJoCo's default pyramidal cones do, slightly, and a truck turned
  by a random heading drifted 10 m from the same motion turned back within 60 s).
  Emulated state (documented in README): the chassis pose (position, orientation quaternion)
  and velocity, the steering angle and rate, and the four wheel spin rates. The wheels'
  rotation angles are left out: a round wheel looks and rolls the same at any angle, so they
  change nothing in the future motion.
-->
<mujoco model="truck">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -9.81" integrator="Euler" cone="elliptic"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <geom friction="1.0 0.01 0.001" solref="0.02 1"/>
    <joint damping="0.05"/>
  </default>
  <custom>
    <text name="neuroanimator:state" data="exclude=wheel_fl wheel_fr wheel_rl wheel_rr"/>
  </custom>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".42 .46 .4" rgb2=".34 .38 .32" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="80 80" reflectance="0"/>
    <material name="body" rgba="0.85 0.2 0.15 1"/>
    <material name="cab" rgba="0.9 0.85 0.8 1"/>
    <material name="tyre" rgba="0.12 0.12 0.12 1"/>
    <material name="hub" rgba="0.75 0.75 0.75 1"/>
  </asset>
  <worldbody>
    <light pos="0 -10 20" dir="0 0.5 -1" diffuse="0.9 0.9 0.9" directional="true"/>
    <geom name="ground" type="plane" size="400 400 0.1" material="grid"/>
    <body name="chassis" pos="0 0 0.55">
      <!-- rides with the chassis: always seen from behind and above -->
      <camera name="follow" pos="-7 0 4" xyaxes="0 -1 0 0.5 0 0.87"/>
      <freejoint name="root"/>
      <geom name="frame" type="box" size="1.2 0.6 0.2" mass="40" material="body"/>
      <geom name="cab" type="box" size="0.35 0.55 0.3" pos="0.75 0 0.45" mass="0" material="cab" contype="0" conaffinity="0"/>
      <body name="steer" pos="0.8 0 -0.25">
        <joint name="steer" type="hinge" axis="0 0 1" range="-0.5 0.5" damping="0.5"/>
        <geom name="axle_f" type="capsule" fromto="0 -0.6 0 0 0.6 0" size="0.04" mass="0.5" material="hub" contype="0" conaffinity="0"/>
        <body name="wheel_fl" pos="0 0.65 0">
          <joint name="wheel_fl" type="hinge" axis="0 1 0"/>
          <geom name="contact_fl" type="sphere" size="0.3" mass="2" group="3" rgba="0 0 0 0"/>
          <geom name="tyre_fl" type="cylinder" size="0.3 0.1" euler="1.5708 0 0" mass="0" material="tyre" contype="0" conaffinity="0"/>
          <geom name="hub_fl" type="box" size="0.22 0.105 0.04" mass="0" material="hub" contype="0" conaffinity="0"/>
        </body>
        <body name="wheel_fr" pos="0 -0.65 0">
          <joint name="wheel_fr" type="hinge" axis="0 1 0"/>
          <geom name="contact_fr" type="sphere" size="0.3" mass="2" group="3" rgba="0 0 0 0"/>
          <geom name="tyre_fr" type="cylinder" size="0.3 0.1" euler="1.5708 0 0" mass="0" material="tyre" contype="0" conaffinity="0"/>
          <geom name="hub_fr" type="box" size="0.22 0.105 0.04" mass="0" material="hub" contype="0" conaffinity="0"/>
        </body>
      </body>
      <body name="wheel_rl" pos="-0.8 0.65 -0.25">
        <joint name="wheel_rl" type="hinge" axis="0 1 0"/>
        <geom name="contact_rl" type="sphere" size="0.3" mass="2" group="3" rgba="0 0 0 0"/>
          <geom name="tyre_rl" type="cylinder" size="0.3 0.1" euler="1.5708 0 0" mass="0" material="tyre" contype="0" conaffinity="0"/>
        <geom name="hub_rl" type="box" size="0.22 0.105 0.04" mass="0" material="hub" contype="0" conaffinity="0"/>
      </body>
      <body name="wheel_rr" pos="-0.8 -0.65 -0.25">
        <joint name="wheel_rr" type="hinge" axis="0 1 0"/>
        <geom name="contact_rr" type="sphere" size="0.3" mass="2" group="3" rgba="0 0 0 0"/>
          <geom name="tyre_rr" type="cylinder" size="0.3 0.1" euler="1.5708 0 0" mass="0" material="tyre" contype="0" conaffinity="0"/>
        <geom name="hub_rr" type="box" size="0.22 0.105 0.04" mass="0" material="hub" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="chassis" body2="steer"/>
    <exclude body1="chassis" body2="wheel_rl"/>
    <exclude body1="chassis" body2="wheel_rr"/>
    <exclude body1="chassis" body2="wheel_fl"/>
    <exclude body1="chassis" body2="wheel_fr"/>
    <exclude body1="steer" body2="wheel_fl"/>
    <exclude body1="steer" body2="wheel_fr"/>
  </contact>
  <tendon>
    <fixed name="rear_axle">
      <joint joint="wheel_rl" coef="1"/>
      <joint joint="wheel_rr" coef="1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="drive" tendon="rear_axle" gear="10" ctrlrange="-1 1"/>
    <velocity name="steering_rate" joint="steer" kv="20" ctrlrange="-0.8 0.8"/>
  </actuator>
</mujoco>
