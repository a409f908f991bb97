description: "Seed figure 6: the problem of estimating velocity and acceleration from noisy positions: the noisy four-channel run of figure 5 with raw backward differences (no filter)."
extends: fig05_four_channel_noise.yaml
sensors:
  master:
    estimator: {type: difference}
  slave:
    estimator: {type: difference}
