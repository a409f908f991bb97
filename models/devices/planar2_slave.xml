<!-- A 2-DoF planar slave arm: two hinge joints about z, links in the x-y plane, a sphere tip.

     Kinematics (planar trig, the closed form tests/test_devices.py checks):
       x = l1 cos q1 + l2 cos(q1 + q2),  y = l1 sin q1 + l2 sin(q1 + q2),  z = 0,  l1 = 0.40 m, l2 = 0.35 m.
     Site `ee` is the centre of the tip sphere `ee_tip` (radius 0.015 m), the geom that touches the
     environment. Every geom has contype = conaffinity = 0: the contact with the environment is an explicit
     <pair> that teleop_mj.core.contact adds with its own solref (so devices of several worlds in one model
     never touch each other). Masses and inertias from the geoms (approximations of a light lab arm).
     No actuators, no sensors. See docs/devices.md. -->
<mujoco model="planar2_slave">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1"/>
    <joint type="hinge" axis="0 0 1" damping="0.5" armature="0.01"/>
  </default>
  <worldbody>
    <body name="base">
      <geom name="base" type="cylinder" size="0.06 0.04" pos="0 0 -0.06" mass="5" rgba="0.3 0.3 0.3 1"/>
      <body name="link1">
        <joint name="q1" range="-2.5 2.5"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0.40 0 0" size="0.03" mass="1.8"/>
        <body name="link2" pos="0.40 0 0">
          <joint name="q2" range="-2.6 2.6"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0.35 0 0" size="0.025" mass="1.2"/>
          <geom name="ee_tip" type="sphere" pos="0.35 0 0" size="0.015" mass="0.05" rgba="0.8 0.1 0.1 1"/>
          <site name="ee" pos="0.35 0 0" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0.5 -1.0"/>
  </keyframe>
</mujoco>
