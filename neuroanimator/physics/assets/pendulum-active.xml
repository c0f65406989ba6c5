<!--
  pendulum-active: the NeuroAnimator paper's 3-link planar pendulum (active: a motor torque at each joint).
  Pinned parameters (benchmarks compare against these over time; do not edit):
  3 uniform rods, length 0.5 m, mass 1.0 kg each (inertia about the centre m L^2 / 12),
  gravity 9.81 m/s^2, viscous joint damping 0.3 N m s/rad, dt = 0.01 s,
  motor torques limited to +-1 N m, external forces horizontal at each link's centre of mass, +-2 N.
  The links cannot touch anything, so contacts are disabled; the semi-implicit Euler integrator
  (implicit in joint damping) is the cheapest one that is stable at this dt.
-->
<mujoco model="pendulum-active">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -9.81" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .15 .2" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance=".1"/>
    <material name="link1" rgba="0.85 0.35 0.25 1"/>
    <material name="link2" rgba="0.95 0.65 0.2 1"/>
    <material name="link3" rgba="0.3 0.7 0.35 1"/>
  </asset>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" pos="0 0 -0.2" size="3 3 0.1" material="grid" contype="0" conaffinity="0"/>
    <geom name="mount" type="box" pos="0 0 1.8" size="0.3 0.05 0.02" rgba=".5 .5 .5 1" contype="0" conaffinity="0"/>
    <camera name="front" pos="0 -3.3 1.0" xyaxes="1 0 0 0 0 1"/>
    <body name="base" pos="0 0 1.8">
      <body name="link1" pos="0 0 0">
        <joint name="joint1" type="hinge" axis="0 1 0" damping="0.3"/>
        <inertial pos="0 0 -0.25" mass="1.0" diaginertia="0.0208333333333 0.0208333333333 1e-6"/>
        <geom name="rod1" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" material="link1"/>
        <site name="tip1" pos="0 0 -0.5" size="0.035"/>
        <body name="link2" pos="0 0 -0.5">
          <joint name="joint2" type="hinge" axis="0 1 0" damping="0.3"/>
          <inertial pos="0 0 -0.25" mass="1.0" diaginertia="0.0208333333333 0.0208333333333 1e-6"/>
          <geom name="rod2" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" material="link2"/>
          <site name="tip2" pos="0 0 -0.5" size="0.035"/>
          <body name="link3" pos="0 0 -0.5">
            <joint name="joint3" type="hinge" axis="0 1 0" damping="0.3"/>
            <inertial pos="0 0 -0.25" mass="1.0" diaginertia="0.0208333333333 0.0208333333333 1e-6"/>
            <geom name="rod3" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" material="link3"/>
            <site name="tip3" pos="0 0 -0.5" size="0.035"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque1" joint="joint1" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="torque2" joint="joint2" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="torque3" joint="joint3" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
