# Measurement noise of the seed's noisy runs (seed figures 5, 6, 16, 21, 29, 34): encoder quantum 10 µm,
# Gaussian position noise 0.1 mm and force noise 0.1 N on both sides. Experiments extend this file and
# pick the estimator of velocity and acceleration.
sensors:
  master:
    position_resolution: 1.0e-5
    position_noise: 1.0e-4
    force_noise: 0.1
  slave:
    position_resolution: 1.0e-5
    position_noise: 1.0e-4
    force_noise: 0.1
