# Issue 16's multi-DoF comparison: the shipped 3-DoF desktop haptic device (phantom3) driving the shipped
# 7-DoF arm (panda7) in a 3-D position task onto a horizontal plane, 10 samples of delay each way, 1 kHz.
# The plane lies 1 cm below the arm's tip sphere at the start (the tip's centre starts at z = 0.5203 m, its
# radius is 0.01 m). The operator's intention PID follows a path into the surface: approach and press
# (z: down 2 cm over 0.2-1.0 s, 1 cm beyond the surface, about 2 N through the PID's kp), then slide along
# it (x: 6 cm over 1.5-3.0 s while y swings 2 cm at 0.5 Hz from 1.5 s). Experiments extend this file and set the architecture.
sim:
  dt: 0.001
  duration: 4.0
  integrator: implicitfast
master:
  model: devices/phantom3.xml
  end_effector: ee
slave:
  model: devices/panda7.xml
  end_effector: ee
environment:
  type: plane
  position: [0.3, 0.0, 0.5]
  normal: [0.0, 0.0, 1.0]
  stiffness: 2000.0
  damping: 20.0
operator:
  type: pid
  kp: 200.0
  ki: 0.0
  kd: 5.0
  reference:
    - {type: ramp, amplitude: 0.06, start: 1.5, rise: 1.5}
    - {type: sine, amplitude: 0.02, frequency: 0.5, start: 1.5}
    - {type: ramp, amplitude: -0.02, start: 0.2, rise: 0.8}
channel:
  delay: 10
recording:
  rerun: false
