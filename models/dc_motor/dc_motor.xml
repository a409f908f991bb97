<!--
  A DC motor as a rotor on a hinge: J dw/dt + b w = G V, i.e. tau dw/dt + w = k V with
  tau = J / b and k = G / b  (seed §4, docs/algorithms.md §5.2).

  The numbers below are the seed's k = 15.226487 rad/s/V, tau = 1.212946 s with b = 1e-3 N m s/rad:
  J = tau b = 1.212946e-3 kg m^2, G = k b = 1.5226487e-2 N m/V. teleop_mj.dc_motor.load_dc_motor()
  overwrites J, b and G from the k and tau it is given (via MjSpec), so these are only defaults.
  ctrl is the voltage V [V]; the motor actuator applies the torque G V.
-->
<mujoco model="dc_motor">
  <!-- RK4: with ctrl held over the step, the samples are those of the continuous motor under a zero-order
       hold to ~1e-10 (Euler's semi-implicit position and implicit damping are off by ~h/tau, 0.4 % at
       h = 2 ms, tau = 0.27 s, which an identification sees) -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 0"/>
  <worldbody>
    <body name="rotor">
      <!-- symmetric inertia so that MuJoCo's A + B >= C check holds; only the z entry matters -->
      <inertial pos="0 0 0" mass="0.1" diaginertia="1.212946e-3 1.212946e-3 1.212946e-3"/>
      <joint name="shaft" type="hinge" axis="0 0 1" damping="1e-3"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor" joint="shaft" gear="1.5226487e-2" ctrllimited="true" ctrlrange="-24 24"/>
  </actuator>
  <sensor>
    <jointpos name="angle" joint="shaft"/>
    <jointvel name="speed" joint="shaft"/>
  </sensor>
</mujoco>
