<!-- The teleoperation scene: master, slave and the wall of the remote environment.

     The wall force is MuJoCo's: an upper joint limit on x_s at environment.position, whose solref and
     solimp are computed in code (teleop_mj/plant.py) from environment.stiffness/damping and the slave's
     dof_invweight0 so that the limit force is exactly Ke * penetration + Be * velocity, clamped at >= 0
     (a unilateral constraint never pulls). The sensor f_e reads that force. The wall geom is visual only;
     its face is placed at environment.position in code. -->
<mujoco model="teleop">
  <compiler angle="radian" autolimits="true"/>
  <!-- warmstart off: the constraint solver starts every step from the unconstrained acceleration. With a
       warm start MuJoCo picks the starting point by one cost summed over the whole model, so the worlds of
       a lockstep sweep (teleop_mj/core/worlds.py) could start a world's solve elsewhere than its single
       run does; cold, every world's wall is solved exactly as in its own model: bit for bit
       (tests/test_worlds.py). Newton still converges in one iteration for a joint limit. -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0">
    <flag warmstart="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <include file="master.xml"/>
  <include file="slave.xml"/>
  <worldbody>
    <light pos="0.5 0.2 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" pos="0 0 -0.1" size="2 2 0.01" rgba="0.85 0.85 0.85 1"/>
    <body name="wall" pos="0.8 0 0">
      <geom name="wall" type="box" pos="0.01 0 0" size="0.01 0.15 0.15" rgba="0.5 0.5 0.5 0.8"/>
    </body>
  </worldbody>
  <sensor>
    <jointlimitfrc name="f_e" joint="x_s"/>
  </sensor>
</mujoco>
