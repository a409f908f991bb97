description: "Seed figure 27: two-layer Position-Force in contact at 0.8 m (Ke = 200, Be = 10), sinusoidal reference, enough initial energy in the tanks (20 J each)."
extends: base/seed.yaml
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
