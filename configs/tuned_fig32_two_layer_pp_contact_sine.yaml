# Tuned transparency layer (issue 12.7): equal PD on both sides, 200 N s/m / 10^4 N/m. The shipped K_m / K_s =
# 1/4 (16, 10 against 64, 40) feeds back to the operator a quarter of the coupling force (23 % of f_e in
# contact), and the soft slave PD lags by 11 cm; 50 J in each tank. The passivity layer is the seed's.
description: "Seed figure 32, tuned transparency layer: two-layer PP in contact at 0.8 m (Ke = 200, Be = 10), 10-sample delay; master and slave PD 200 N s/m / 10^4 N/m (K_m = K_s: f_h ~ f_e), 50 J in each tank."
extends: fig32_two_layer_pp_contact_sine.yaml
architecture:
  b_m: 200.0
  k_m: 10000.0
  b_s: 200.0
  k_s: 10000.0
  h_m0: 50.0
  h_s0: 50.0
