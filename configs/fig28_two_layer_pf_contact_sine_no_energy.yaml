description: "Seed figure 28: two-layer Position-Force in contact at 0.8 m with no initial energy in the tanks; the passivity layer cuts the transparency demands (compare tau_* with tau_*_tl). The TLC gain alpha is raised to 20 so that the operator pays the energy fast enough to reach the wall (the seed adjusted its values per scenario)."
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
  alpha: 20.0  # the seed's 0.1 refills an empty tank at <= 0.05 N s/m: too slow to ever reach the wall in 20 s
  beta: 0.01
  h_d: 0.5
  h_m0: 0.0
  h_s0: 0.0
  saturation: predictive
  tau_max: 100.0
