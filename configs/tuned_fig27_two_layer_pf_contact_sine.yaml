# Tuned transparency layer (issue 12.7): the slave PD 200 N s/m / 10^4 N/m instead of 64 / 40 (which lags the
# master by 11-13 cm and presses the wall with 11 N), and 50 J in each tank: with 20 J the slave tank runs dry
# near the end of the free-motion run (the slave damping alone takes ~2 W) and the slave stops following.
# The passivity layer is untouched (alpha, beta, H_d are the seed's).
description: "Seed figure 27, tuned transparency layer: two-layer PF in contact at 0.8 m (Ke = 200, Be = 10), 10-sample delay; slave PD 200 N s/m / 10^4 N/m, 50 J in each tank: the wall rendered (~31 N, f_h ~ f_e)."
extends: fig27_two_layer_pf_contact_sine.yaml
architecture:
  b_s: 200.0
  k_s: 10000.0
  h_m0: 50.0
  h_s0: 50.0
