description: "The noisy four-channel run of seed figure 5 with the steady-state Kalman filter of seed section 3 in the loop (R = noise variance 1e-8 m^2, q = 1e5), the fix the seed announces after figure 6."
extends: [fig05_four_channel_noise.yaml, base/kalman.yaml]
