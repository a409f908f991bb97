description: "Plain position-position coupling, no delay, in contact at 0.8 m (baseline)."
extends: base/seed.yaml
architecture:
  type: pp
