description: "Seed figure 5: four-channel in contact with white measurement noise and a faster sine (0.5 Hz); velocities and accelerations by backward difference with a 20 Hz low-pass (the seed's discretised derivative blocks)."
extends: fig03_four_channel_contact_sine.yaml
sim:
  duration: 10.0
operator:
  reference:
    type: sine
    amplitude: 1.0
    frequency: 0.5
sensors:
  master:
    position_resolution: 1.0e-5
    position_noise: 1.0e-4
    force_noise: 0.1
    estimator: {type: difference, cutoff_hz: 20.0}
  slave:
    position_resolution: 1.0e-5
    position_noise: 1.0e-4
    force_noise: 0.1
    estimator: {type: difference, cutoff_hz: 20.0}
