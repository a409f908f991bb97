description: "Seed figure 21: scattering PP in contact at 0.8 m with noisy measurements, delay 2 samples, wave-domain low-pass at 10 Hz. The seed uses Kalman estimators; until teleop_mj.estimation is merged this runs with the ideal velocity (see docs/scattering.md)."
extends: fig20_scattering_pp_contact_sine.yaml
channel:
  delay: 2
sensors:
  # After the estimation branch is merged: add `estimator: {type: kf_ss}` on both sides (seed §3 q, r).
  master:
    position_noise: 1.0e-4
    force_noise: 0.1
  slave:
    position_noise: 1.0e-4
    force_noise: 0.1
