description: "Seed figure 21: scattering PP in contact at 0.8 m with noisy measurements and steady-state Kalman filters, delay 2 samples, wave-domain low-pass at 10 Hz."
extends: [fig20_scattering_pp_contact_sine.yaml, base/noisy.yaml, base/kalman.yaml]
channel:
  delay: 2
