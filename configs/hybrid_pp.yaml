# Reference position-position: C1 = Cs, C4 = -Cm, C2 = C3 = 0. Llewellyn eta_min = 1.0019 over
# w in [0.1, 1e3] rad/s: absolutely stable (docs/algorithms.md §1.4).
description: "Hybrid analysis: reference position-position; Llewellyn eta_min 1.0019, absolutely stable."
extends: base/hybrid.yaml
name: hybrid_pp
architecture:
  type: pp
  b_m: 16.0
  k_m: 10.0
  b_s: 64.0
  k_s: 40.0
