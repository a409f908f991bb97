<!-- A 3-DoF pen-type desktop haptic device with the kinematics of the Phantom Omni / Geomagic Touch:
     base yaw (q1), shoulder (q2), elbow (q3); the passive gimbal is not modelled (the stylus is fixed to
     the forearm). Link lengths l1 = l2 = 0.13335 m (the kinematics literature of the device, see
     docs/devices.md).

     Frames: world z up; at q = 0 the upper arm points along +x (horizontal) and the forearm straight down.
     The published forward kinematics (Cavusoglu et al. 2002, frame y up, z towards the user) uses the
     ABSOLUTE elbow angle theta3 of the device's parallelogram drive; this serial model's q3 is relative to
     the upper arm, so theta1 = q1, theta2 = q2, theta3 = q2 + q3, and the published frame maps to the world
     as (x, y, z)_world = (z_p + l1, x_p, y_p + h_s - l2) with h_s = 0.16 m the shoulder height. The joint
     axes (-z, -y, -y) give the published signs. Site `ee` is the gimbal centre (the end of the forearm).

     Masses, damping, armature and limits are approximations (labelled in docs/devices.md). No actuators, no
     sensors: the engine adds its own. Every geom is visual. -->
<mujoco model="phantom3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.8 0.8 0.82 1"/>
    <joint type="hinge" damping="0.001" armature="0.0002"/>
  </default>
  <worldbody>
    <body name="base">
      <geom name="base" type="box" size="0.08 0.08 0.02" pos="-0.03 0 0.02" mass="1.0" rgba="0.25 0.25 0.25 1"/>
      <body name="turret" pos="0 0 0.04">
        <joint name="q1" axis="0 0 -1" range="-1.0 1.0"/>
        <geom name="turret" type="cylinder" size="0.035 0.06" pos="0 0 0.06" mass="0.12"/>
        <body name="upper_arm" pos="0 0 0.12">
          <joint name="q2" axis="0 -1 0" range="-0.5 1.75"/>
          <geom name="upper_arm" type="capsule" fromto="0 0 0 0.13335 0 0" size="0.008" mass="0.04"/>
          <body name="forearm" pos="0.13335 0 0">
            <joint name="q3" axis="0 -1 0" range="-2.5 1.5"/>
            <geom name="forearm" type="capsule" fromto="0 0 0 0 0 -0.13335" size="0.006" mass="0.03"/>
            <geom name="stylus" type="capsule" fromto="0 0 -0.13335 0.07 0 -0.13335" size="0.006" mass="0.03"
                  rgba="0.2 0.4 0.8 1"/>
            <site name="ee" pos="0 0 -0.13335" size="0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 0.3 0.2"/>
  </keyframe>
</mujoco>
