<!-- Master haptic device: one prismatic joint along +x. Mass and damping are overridden from the config
     (master.mass, master.damping); the values here are the seed's (0.5 kg, 5 N s/m). -->
<mujoco model="master">
  <worldbody>
    <body name="master" pos="0 0.4 0">
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <joint name="x_m" type="slide" axis="1 0 0" damping="5"/>
      <geom name="master_handle" type="box" size="0.04 0.04 0.04" rgba="0.2 0.5 0.9 1"/>
      <geom name="master_stick" type="capsule" fromto="0 0 0.04 0 0 0.18" size="0.012" rgba="0.2 0.5 0.9 1"/>
      <site name="master_tip" pos="0.04 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- tau_m: the coupling's actuator force; f_h: the operator's hand on the handle. Unlimited. -->
    <motor name="tau_m" joint="x_m" gear="1"/>
    <motor name="f_h" joint="x_m" gear="1"/>
  </actuator>
</mujoco>
