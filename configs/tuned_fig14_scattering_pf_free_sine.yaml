# Tuned local controllers (issue 12.7): the shipped slave PD (64 N s/m, 40 N/m) is so soft against the
# wall (Ke = 200 N/m) that the slave lags the master by 10-20 cm and presses the wall with 6-11 N instead of
# the ~31 N of the undelayed four-channel (fig03). A stiff slave PD (200 N s/m, 10^4 N/m: 70 rad/s, damping
# ratio 0.7 on the 2 kg slave) and a wave impedance b = 50 N s/m (the channel compliance T/b halves) give the
# seed's "minimal delay" tracking and a rendered wall (channel compliance: docs/algorithms.md §2.4).
description: "Seed figure 14, tuned local controllers: scattering PF in free motion, 10-sample delay, wave low-pass 100 Hz; b = 50 N s/m, slave PD 200 N s/m / 10^4 N/m (the seed's 'minimal delay' tracking)."
extends: fig14_scattering_pf_free_sine.yaml
architecture:
  b: 50.0
  b_s: 200.0
  k_s: 10000.0
