description: "Seed figure 16: scattering PF in contact at 0.8 m with noisy position and force measurements, wave-domain low-pass at 10 Hz. The seed uses Kalman estimators; until teleop_mj.estimation is merged this runs with the ideal velocity (see docs/scattering.md)."
extends: fig15_scattering_pf_contact_sine.yaml
sensors:
  # After the estimation branch is merged: add `estimator: {type: kf_ss}` on both sides (seed §3 q, r).
  master:
    position_noise: 1.0e-4
    force_noise: 0.1
  slave:
    position_noise: 1.0e-4
    force_noise: 0.1
