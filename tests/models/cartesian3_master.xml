<!-- Test fixture: three independent 1-DoF masters (slides along x, y, z), each the 1-DoF scene's master
     (0.5 kg, 5 N s/m), no gravity: with task: joints, a d = 3 run is three 1-DoF runs side by side. -->
<mujoco model="cartesian3_master">
  <option gravity="0 0 0"/>
  <default><geom contype="0" conaffinity="0" type="box" size="0.02 0.02 0.02"/></default>
  <worldbody>
    <body name="bx"><inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <joint name="jx" type="slide" axis="1 0 0" damping="5"/><geom/></body>
    <body name="by"><inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <joint name="jy" type="slide" axis="0 1 0" damping="5"/><geom/></body>
    <body name="bz"><inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <joint name="jz" type="slide" axis="0 0 1" damping="5"/><geom/></body>
  </worldbody>
</mujoco>
