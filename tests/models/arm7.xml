<!-- Test fixture (and the bench's fallback slave until models/devices/panda7.xml is in the tree): a 7-DoF
     arm with the joint-axis pattern of a common research arm (z y z y z y z), primitive geoms and
     approximate masses, gravity on; the home pose (q = 0) is bent at joints 4 and 6 (not singular).
     Site ee at the flange. -->
<mujoco model="arm7">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <default><joint damping="0.5" limited="true" range="-2.8 2.8"/><geom type="capsule" size="0.04" contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="l1" pos="0 0 0.333">
      <joint name="j1" axis="0 0 1"/>
      <geom fromto="0 0 -0.333 0 0 0" mass="4.0"/>
      <body name="l2">
        <joint name="j2" axis="0 1 0" range="-1.7 1.7"/>
        <geom fromto="0 0 0 0 0 0.1" mass="3.0"/>
        <body name="l3" pos="0 0 0.316">
          <joint name="j3" axis="0 0 1"/>
          <geom fromto="0 0 -0.216 0 0 0" mass="3.0"/>
          <body name="l4" pos="0.0825 0 0">
            <joint name="j4" axis="0 -1 0" range="-3.0 -0.07" ref="-1.5"/>
            <geom fromto="0 0 0 0.3 0 0" mass="2.5"/>
            <body name="l5" pos="0.384 0 0">
              <joint name="j5" axis="1 0 0"/>
              <geom fromto="-0.08 0 0 0 0 0" mass="1.2"/>
              <body name="l6" pos="0 0 0">
                <joint name="j6" axis="0 -1 0" range="-0.01 3.7" ref="1.5"/>
                <geom fromto="0 0 0 0.088 0 -0.05" mass="1.5"/>
                <body name="l7" pos="0.088 0 -0.05">
                  <joint name="j7" axis="0 0 -1"/>
                  <geom fromto="0 0 0 0 0 -0.107" size="0.03" mass="0.5"/>
                  <site name="ee" pos="0 0 -0.107"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
