<!-- Test fixture: a redundant 4-DoF arm (base yaw, three pitch joints) for a 3-D position task, gravity
     on; home pose (q = 0): link 2 horizontal, link 3 down, link 4 horizontal. Site ee at the tip. -->
<mujoco model="arm4">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <default><joint damping="0.5" limited="true" range="-2 2"/><geom type="capsule" size="0.02" contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="l1" pos="0 0 0.3">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom fromto="0 0 -0.3 0 0 0" mass="2"/>
      <body name="l2">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <geom fromto="0 0 0 0.25 0 0" mass="1.2"/>
        <body name="l3" pos="0.25 0 0">
          <joint name="j3" type="hinge" axis="0 1 0"/>
          <geom fromto="0 0 0 0 0 -0.2" mass="0.8"/>
          <body name="l4" pos="0 0 -0.2">
            <joint name="j4" type="hinge" axis="0 1 0"/>
            <geom fromto="0 0 0 0.1 0 0" mass="0.3"/>
            <site name="ee" pos="0.1 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
