# Common settings of the hybrid two-port analyses (docs/algorithms.md §0 reference parameters):
# master 0.5 kg / 0.3 N s/m, slave 2 kg / 1.2 N s/m, 1 kHz, no delay, a wall with Ke = 200 N/m and
# Be = 100 N s/m (it only enters the transmitted impedance Zt). Local controllers C_m = 16 + 10/s,
# C_s = 64 + 40/s are the architecture defaults (given explicitly where the architecture's differ).
sim:
  dt: 0.001
  duration: 10.0
master:
  mass: 0.5
  damping: 0.3
slave:
  mass: 2.0
  damping: 1.2
environment:
  type: wall
  position: 0.8
  stiffness: 200.0
  damping: 100.0
channel:
  delay: 0
