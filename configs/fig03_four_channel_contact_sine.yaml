description: "Seed figure 3: four-channel architecture in contact with the wall at 0.8 m (Ke = 200), sinusoidal reference; transparency f_e = f_h in contact."
extends: base/seed.yaml
architecture:
  type: four_channel
  transparent: true
  gamma: 0.9
