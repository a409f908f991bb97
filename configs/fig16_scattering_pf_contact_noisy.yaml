description: "Seed figure 16: scattering PF in contact at 0.8 m with noisy position and force measurements, steady-state Kalman filters on both sides, wave-domain low-pass at 10 Hz."
extends: [fig15_scattering_pf_contact_sine.yaml, base/noisy.yaml, base/kalman.yaml]
