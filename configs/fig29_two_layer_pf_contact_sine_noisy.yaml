description: "Seed figure 29: two-layer Position-Force in contact at 0.8 m with full initial energies (20 J each), noisy position and force sensing and steady-state Kalman filters on both sides."
extends: [base/seed.yaml, base/noisy.yaml, base/kalman.yaml]
environment:
  type: wall
  position: 0.8
  stiffness: 200.0
  damping: 10.0
channel:
  delay: 10
architecture:
  type: two_layer_pf
  alpha: 0.1
  beta: 0.01
  h_d: 0.5
  h_m0: 20.0
  h_s0: 20.0
  saturation: predictive
  tau_max: 100.0
