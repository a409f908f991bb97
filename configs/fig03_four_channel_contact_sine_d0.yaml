description: "Seed figure 3 with D_m = D_s = 0."
extends: fig03_four_channel_contact_sine.yaml
master:
  damping: 0.0
slave:
  damping: 0.0
