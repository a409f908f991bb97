# Reference non-ideal four-channel: C1 = Cs = 64 + 40/s, C4 = -Cm = -(16 + 10/s), C2 = C3 = 1.
# Llewellyn eta_min = 0.80: not absolutely stable. H̄22 = 0 (force conditions C2 = 1 + Cmf, C3 = 1 + Csf).
# Used for the identification check (docs/algorithms.md §1.5).
description: "Hybrid analysis: reference non-ideal four-channel (C1 = Cs, C4 = -Cm, C2 = C3 = 1); Llewellyn eta_min 0.80, not absolutely stable; identification check."
extends: base/hybrid.yaml
name: hybrid_4ch
architecture:
  type: four_channel
  transparent: false
  b_m: 16.0
  k_m: 10.0
  b_s: 64.0
  k_s: 40.0
  c1: {mass: 0.0, damping: 64.0, stiffness: 40.0}
  c4: {mass: 0.0, damping: -16.0, stiffness: -10.0}
  c2: 1.0
  c3: 1.0
