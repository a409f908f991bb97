description: "Seed figure 30: two-layer Position-Force in contact at 0.8 m with a unit step reference at 0.5 s and the operator's integral action removed (operator.ki = 0); 20 J in each tank."
extends: base/seed.yaml
sim:
  duration: 10.0
environment:
  type: wall
  position: 0.8
  stiffness: 200.0
  damping: 10.0
operator:
  type: pid
  reference:
    type: step
    amplitude: 1.0
    start: 0.5
  ki: 0.0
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
