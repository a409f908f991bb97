description: "Seed figure 2, initial case: four-channel in free motion with D_m = D_s = 0."
extends: fig02_four_channel_free_sine.yaml
master:
  damping: 0.0
slave:
  damping: 0.0
