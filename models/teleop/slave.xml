<!-- Slave robot: one prismatic joint along +x. Mass and damping are overridden from the config
     (slave.mass, slave.damping); the values here are the seed's (2 kg, 10 N s/m). -->
<mujoco model="slave">
  <worldbody>
    <body name="slave" pos="0 0 0">
      <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
      <!-- The wall of the remote environment is this joint's upper limit (scene.xml's f_e sensor reads its
           force, and MuJoCo requires a limited joint there). 0.8 m is the seed's wall; teleop_mj/plant.py
           sets the range from environment.position (and moves it out of reach for environment.type none). -->
      <joint name="x_s" type="slide" axis="1 0 0" damping="10" range="-1000000 0.8"/>
      <!-- The body origin is the tip that touches the wall: the box sits behind it. -->
      <geom name="slave_body" type="box" pos="-0.06 0 0" size="0.06 0.06 0.06" rgba="0.9 0.5 0.2 1"/>
      <site name="slave_tip" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau_s" joint="x_s" gear="1"/>
  </actuator>
</mujoco>
