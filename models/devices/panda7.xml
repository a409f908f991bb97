<!-- A 7-DoF arm with the kinematics of the Franka Emika Panda, from its published modified (Craig) DH
     parameters (Franka Control Interface documentation):

       joint   a [m]     d [m]    alpha [rad]
         1     0         0.333     0
         2     0         0         -pi/2
         3     0         0.316      pi/2
         4     0.0825    0          pi/2
         5    -0.0825    0.384     -pi/2
         6     0         0          pi/2
         7     0.088     0          pi/2
       flange  0         0.107      0

     Each body is DH frame i: pos = (a, -d sin alpha, d cos alpha) and quat = Rx(alpha) Rz(theta_home) in
     its parent, with the hinge about its z axis and ref = theta_home, so qpos is the DH angle theta and
     qpos0 is the home pose (Franka's "ready" pose 0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4; keyframe `home`),
     the flange 0.59 m above the base plane (a table top at z = 0).
     Joint limits: Franka's datasheet. Link masses, centres of mass and inertia tensors (in the DH link
     frames): Gaz et al. 2019, RA-L 4(4), as transcribed in docs/devices.md. Damping and armature:
     approximations. A probe (0.1 kg) on the flange carries the tip sphere `ee_tip` (radius 0.01 m) and
     site `ee` at its centre, 0.07 m beyond the flange (site `flange`). Every geom has contype =
     conaffinity = 0: the contact with the environment is an explicit <pair> (teleop_mj.core.contact).
     No actuators, no sensors: the engine adds its own. See docs/devices.md. -->
<mujoco model="panda7">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" type="capsule" rgba="0.95 0.95 0.95 1"/>
    <joint type="hinge" axis="0 0 1" damping="1.0" armature="0.1"/>
  </default>
  <worldbody>
    <body name="link0">
      <geom name="base_plate" type="cylinder" size="0.11 0.01" pos="-0.04 0 0.01" rgba="0.3 0.3 0.3 1"/>
      <geom name="link0" fromto="0 0 0.02 0 0 0.22" size="0.06"/>
      <body name="link1" pos="0 0 0.333">
        <joint name="joint1" range="-2.8973 2.8973"/>
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
                  fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <geom name="link1" fromto="0 0 -0.12 0 0 0" size="0.06"/>
        <body name="link2" quat="0.6532814824381883 -0.6532814824381882 -0.27059805007309845 -0.2705980500730985">
          <joint name="joint2" range="-1.7628 1.7628" ref="-0.7853981633974483"/>
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
                    fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <geom name="link2" fromto="0 0 0 0 -0.316 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865475 0 0">
            <joint name="joint3" range="-2.8973 2.8973"/>
            <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502"
                      fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <geom name="link3" fromto="0 0 -0.1 0.0825 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0"
                  quat="0.27059805007309856 0.2705980500730985 0.6532814824381882 -0.6532814824381883">
              <joint name="joint4" range="-3.0718 -0.0698" ref="-2.356194490192345"/>
              <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454"
                        fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <geom name="link4" fromto="0 0 0 -0.0825 0.384 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865475 0 0">
                <joint name="joint5" range="-2.8973 2.8973"/>
                <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437"
                          fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <geom name="link5" fromto="0 0 -0.12 0 0 0" size="0.05"/>
                <body name="link6" quat="0.5000000000000001 0.5 -0.4999999999999999 0.5">
                  <joint name="joint6" range="-0.0175 3.7525" ref="1.5707963267948966"/>
                  <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517"
                            fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <geom name="link6" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0"
                        quat="0.6532814824381883 0.6532814824381882 -0.27059805007309845 0.2705980500730985">
                    <joint name="joint7" range="-2.8973 2.8973" ref="0.7853981633974483"/>
                    <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597"
                              fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <geom name="link7" fromto="0 0 0 0 0 0.107" size="0.04"/>
                    <site name="flange" pos="0 0 0.107" size="0.005"/>
                    <body name="probe" pos="0 0 0.107">
                      <inertial mass="0.1" pos="0 0 0.03" diaginertia="4e-5 4e-5 4e-6"/>
                      <geom name="probe" type="cylinder" fromto="0 0 0 0 0 0.06" size="0.008"
                            rgba="0.2 0.2 0.2 1"/>
                      <geom name="ee_tip" type="sphere" pos="0 0 0.07" size="0.01" rgba="0.8 0.1 0.1 1"/>
                      <site name="ee" pos="0 0 0.07" size="0.005"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"/>
  </keyframe>
</mujoco>
