description: "Seed figure 4: four-channel architecture in contact at 0.8 m with a unit step reference."
extends: fig03_four_channel_contact_sine.yaml
sim:
  duration: 10.0
operator:
  reference:
    type: step
    amplitude: 1.0
    start: 0.5
