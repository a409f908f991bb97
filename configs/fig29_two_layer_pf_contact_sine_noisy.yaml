description: "Seed figure 29: two-layer Position-Force in contact at 0.8 m with full initial energies (20 J each) and noisy position sensing. The seed uses Kalman filters; until teleop_mj.estimation is merged this uses the ideal velocity with 0.1 mm position noise (switch sensors.*.estimator.type to kf_ss then)."
extends: base/seed.yaml
environment:
  type: wall
  position: 0.8
  stiffness: 200.0
  damping: 10.0
channel:
  delay: 10
sensors:
  master:
    position_noise: 1.0e-4
    estimator:
      type: ideal
  slave:
    position_noise: 1.0e-4
    estimator:
      type: ideal
architecture:
  type: two_layer_pf
  alpha: 0.1
  beta: 0.01
  h_d: 0.5
  h_m0: 20.0
  h_s0: 20.0
  saturation: predictive
  tau_max: 100.0
