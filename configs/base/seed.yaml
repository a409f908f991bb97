# Common settings of the seed report's experiments (seed §2.1, §5, §6): 1 kHz, master 0.5 kg / 5 N s/m,
# slave 2 kg / 10 N s/m, a wall at 0.8 m with Ke = 200 N/m and Be = 10 N s/m, and the human-intention
# PID tracking a unit sine at 0.1 Hz. Experiments extend this file and change what their figure changes.
sim:
  dt: 0.001
  duration: 20.0
  seed: 0
master:
  mass: 0.5
  damping: 5.0
slave:
  mass: 2.0
  damping: 10.0
environment:
  type: wall
  position: 0.8
  stiffness: 200.0
  damping: 10.0
operator:
  type: pid
  reference:
    type: sine
    amplitude: 1.0
    frequency: 0.1
  kp: 400.0
  ki: 100.0
  kd: 40.0
channel:
  delay: 0
