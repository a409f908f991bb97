description: "Seed figure 2: four-channel architecture in free motion with a sinusoidal reference (D_m = 5, D_s = 10)."
extends: base/seed.yaml
environment:
  type: none
architecture:
  type: four_channel
  transparent: true
  gamma: 0.9
