description: "Seed figure 6: the problem of estimating velocity and acceleration from noisy positions: the noisy four-channel run of figure 5 with raw backward differences (no filter)."
extends: fig05_four_channel_noise.yaml
# cutoff_hz: null is the point of the figure: fig05's estimators have the same type, so they are edited
# key by key, not replaced, and without it the 20 Hz low-pass of figure 5 would be kept.
sensors:
  master:
    estimator: {type: difference, cutoff_hz: null}
  slave:
    estimator: {type: difference, cutoff_hz: null}
