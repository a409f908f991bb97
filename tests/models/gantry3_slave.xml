<!-- Test fixture: a Cartesian gantry slave, three orthogonal slides in series (x carries y carries z), the
     tip sphere ee_tip and the site ee on the last carriage, no gravity. Seen from the site's position task
     [x, y, z] it is decoupled: J = I and M_q = diag(m_x + m_y + m_z, m_y + m_z, m_z) = diag(2, 1, 0.5) kg
     (orthogonal slides share no inertia), damping diag(10, 12, 14) N s/m. -->
<mujoco model="gantry3_slave">
  <option gravity="0 0 0"/>
  <default><geom contype="0" conaffinity="0" type="box" size="0.02 0.02 0.02"/></default>
  <worldbody>
    <body name="cx" pos="0 0 0.3"><inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <joint name="jx" type="slide" axis="1 0 0" damping="10"/><geom/>
      <body name="cy"><inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
        <joint name="jy" type="slide" axis="0 1 0" damping="12"/><geom/>
        <body name="cz"><inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
          <joint name="jz" type="slide" axis="0 0 1" damping="14"/><geom/>
          <geom name="ee_tip" type="sphere" pos="0 0 -0.05" size="0.01"/>
          <site name="ee" pos="0 0 -0.05" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
