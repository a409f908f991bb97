description: "Seed figure 26: two-layer Position-Force in free motion, sinusoidal reference, energy in the tanks (h_m0 = h_s0 = 20 J)."
extends: base/seed.yaml
environment:
  type: none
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
