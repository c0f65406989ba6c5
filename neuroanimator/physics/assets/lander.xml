<!--
  lander: the NeuroAnimator paper's lunar lander (sec. 3.6): a rigid body under lunar gravity
  with four landing legs that touch down on flat ground (MuJoCo contacts), one main thruster
  along the body axis and three independent attitude jets (one torque per body axis, signed).
  Pinned parameters (benchmarks compare against these over time; do not edit):
  hull 8 kg cylinder (radius 0.6 m, height 0.8 m), four legs with 0.5 kg foot pads, total
  10 kg; gravity 1.62 m/s^2 (weight 16.2 N); main thrust 0 to 32.4 N (twice the weight) along
  the body z axis through the centre of mass; attitude torques +-0.2 N m about each body axis (gentle: attitude corrections, not tumbling);
  dt = 0.01 s, semi-implicit Euler (the cheapest integrator stable at this dt with these
  contacts); no sensors; elliptic friction cones:
  friction the same in every horizontal direction, so the physics itself does not depend on
  which way the body faces (MuJoCo's default pyramidal cones do, slightly, and a truck turned
  by a random heading drifted 10 m from the same motion turned back within 60 s).
  State (13, as in the paper): position, orientation quaternion (w x y z), linear velocity
  (world frame), angular velocity (body frame), MuJoCo's free-joint convention.
-->
<mujoco model="lander">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -1.62" integrator="Euler" cone="elliptic"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <geom friction="0.9 0.02 0.002" solref="0.02 1"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".45 .45 .45" rgb2=".35 .35 .35" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0"/>
    <material name="hull" rgba="0.8 0.75 0.55 1"/>
    <material name="leg" rgba="0.5 0.5 0.55 1"/>
  </asset>
  <worldbody>
    <light pos="0 -10 20" dir="0 0.5 -1" diffuse="0.9 0.9 0.9" directional="true"/>
    <geom name="ground" type="plane" size="400 400 0.1" material="grid"/>
    <body name="lander" pos="0 0 4">
      <camera name="follow" mode="trackcom" pos="0 -11 2.5" xyaxes="1 0 0 0 0.22 1"/>
      <freejoint name="root"/>
      <geom name="hull" type="cylinder" size="0.6 0.4" mass="8" material="hull"/>
      <geom name="top" type="sphere" size="0.35" pos="0 0 0.4" mass="0" material="hull" contype="0" conaffinity="0"/>
      <geom name="leg1" type="capsule" fromto="0.45 0 -0.2 1.0 0 -1.0" size="0.04" mass="0" material="leg"/>
      <geom name="leg2" type="capsule" fromto="-0.45 0 -0.2 -1.0 0 -1.0" size="0.04" mass="0" material="leg"/>
      <geom name="leg3" type="capsule" fromto="0 0.45 -0.2 0 1.0 -1.0" size="0.04" mass="0" material="leg"/>
      <geom name="leg4" type="capsule" fromto="0 -0.45 -0.2 0 -1.0 -1.0" size="0.04" mass="0" material="leg"/>
      <geom name="foot1" type="sphere" size="0.1" pos="1.0 0 -1.0" mass="0.5" material="leg"/>
      <geom name="foot2" type="sphere" size="0.1" pos="-1.0 0 -1.0" mass="0.5" material="leg"/>
      <geom name="foot3" type="sphere" size="0.1" pos="0 1.0 -1.0" mass="0.5" material="leg"/>
      <geom name="foot4" type="sphere" size="0.1" pos="0 -1.0 -1.0" mass="0.5" material="leg"/>
      <!-- Firing indicators: drawn with the control's strength, never touching anything. -->
      <geom name="flame:main" type="capsule" fromto="0 0 -0.45 0 0 -1.3" size="0.16" mass="0" rgba="1.0 0.55 0.1 0.9" contype="0" conaffinity="0"/>
      <geom name="flame:roll" type="sphere" size="0.12" pos="0 0.62 0.2" mass="0" rgba="0.6 0.85 1.0 0.9" contype="0" conaffinity="0"/>
      <geom name="flame:pitch" type="sphere" size="0.12" pos="0.62 0 0.2" mass="0" rgba="0.6 0.85 1.0 0.9" contype="0" conaffinity="0"/>
      <geom name="flame:yaw" type="sphere" size="0.12" pos="0 -0.62 0.2" mass="0" rgba="0.6 0.85 1.0 0.9" contype="0" conaffinity="0"/>
      <site name="centre" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="main" site="centre" gear="0 0 32.4 0 0 0" ctrlrange="0 1"/>
    <motor name="roll" site="centre" gear="0 0 0 0.2 0 0" ctrlrange="-1 1"/>
    <motor name="pitch" site="centre" gear="0 0 0 0 0.2 0" ctrlrange="-1 1"/>
    <motor name="yaw" site="centre" gear="0 0 0 0 0 0.2" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
