<!-- A 2-DoF planar master: two hinge joints about z, links in the x-y plane, a stylus (handle) at the tip.

     Kinematics (planar trig, the closed form tests/test_devices.py checks):
       x = l1 cos q1 + l2 cos(q1 + q2),  y = l1 sin q1 + l2 sin(q1 + q2),  z = 0,  l1 = l2 = 0.12 m.
     Site `ee` is the end of link 2, on the stylus axis. Masses and inertias from the geoms (aluminium-tube
     links of a desktop device, approximations). No actuators and no sensors: the engine adds its own.
     Every geom is visual (contype = conaffinity = 0). Gravity acts along -z, parallel to the hinge axes,
     so it does no work on the joints. See docs/devices.md. -->
<mujoco model="planar2_master">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>
    <joint type="hinge" axis="0 0 1" damping="0.002" armature="0.0001"/>
  </default>
  <worldbody>
    <body name="base">
      <geom name="base" type="cylinder" size="0.03 0.02" pos="0 0 -0.03" mass="0.5" rgba="0.3 0.3 0.3 1"/>
      <body name="link1">
        <joint name="q1" range="-1.5708 1.5708"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0.12 0 0" size="0.008" mass="0.08"/>
        <body name="link2" pos="0.12 0 0">
          <joint name="q2" range="-2.6 2.6"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0.12 0 0" size="0.007" mass="0.06"/>
          <geom name="stylus" type="capsule" fromto="0.12 0 0 0.12 0 0.08" size="0.006" mass="0.02"
                rgba="0.2 0.4 0.8 1"/>
          <site name="ee" pos="0.12 0 0" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0.6 -1.2"/>
  </keyframe>
</mujoco>
