description: "Plain position-force coupling, no delay, in contact at 0.8 m (baseline for the four-channel and the scattering/two-layer PF)."
extends: base/seed.yaml
architecture:
  type: pf
