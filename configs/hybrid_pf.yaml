# Reference position-force: C1 = Cs, C2 = 1, C3 = C4 = 0, with the master's local loop Cm = 16 + 10/s
# (the pf architecture's own default is Cm = 0). Llewellyn eta_min = 0.049: not absolutely stable.
description: "Hybrid analysis: reference position-force with the master's local loop Cm = 16 + 10/s; Llewellyn eta_min 0.049, not absolutely stable."
extends: base/hybrid.yaml
name: hybrid_pf
architecture:
  type: pf
  b_m: 16.0
  k_m: 10.0
  b_s: 64.0
  k_s: 40.0
  force_gain: 1.0
