<!-- Test fixture: a 3-DoF spatial arm (base yaw, shoulder and elbow pitch) of a pen-type haptic device's
     layout, gravity on; the home pose (q = 0) has the upper arm horizontal and the forearm down (not
     singular). Site ee at the tip. -->
<mujoco model="arm3">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <default><joint damping="0.02" limited="true"/><geom type="capsule" size="0.008" contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="yaw" type="hinge" axis="0 0 1" range="-1.5 1.5"/>
      <geom fromto="0 0 -0.1 0 0 0" mass="0.1"/>
      <body name="upper">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
        <geom fromto="0 0 0 0.13 0 0" mass="0.06"/>
        <body name="fore" pos="0.13 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
          <geom fromto="0 0 0 0 0 -0.13" mass="0.05"/>
          <site name="ee" pos="0 0 -0.13"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
