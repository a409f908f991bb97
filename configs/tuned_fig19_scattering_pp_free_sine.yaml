# Tuned local controllers (issue 12.7): as tuned_fig14/15, with the same stiff PD on the master side of
# the wave channel (master and slave PD 200 N s/m, 10^4 N/m; b = 50 N s/m). The shipped 64 / 40 PD on both
# sides leave a 20 cm tracking lag and 6 N on the wall.
description: "Seed figure 19, tuned local controllers: scattering PP in free motion, 10-sample delay, wave low-pass 100 Hz; b = 50 N s/m, master and slave PD 200 N s/m / 10^4 N/m."
extends: fig19_scattering_pp_free_sine.yaml
architecture:
  b: 50.0
  b_m: 200.0
  k_m: 10000.0
  b_s: 200.0
  k_s: 10000.0
