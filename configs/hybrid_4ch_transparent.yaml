# Transparent four-channel: C1 = Zs + Cs, C4 = -(Zm + Cm), C2 = 1 + Cmf, C3 = 1 + Csf with the full mass
# feed-forward (gamma = 1). Then H̄ = [[0, 1], [-1, 0]], Zt = Ze and eta = 1 (marginal) in continuous time.
# Do not `run` it: with backward-difference accelerations gamma = 1 diverges in the sampled loop
# (docs/algorithms.md §1.1); `--set architecture.gamma=0.9` gives the implementable variant.
description: "Hybrid analysis: transparent four-channel with full mass feed-forward (gamma = 1): ideal matrices in continuous time; diverges when run in the sampled loop (documented)."
extends: base/hybrid.yaml
name: hybrid_4ch_transparent
architecture:
  type: four_channel
  transparent: true
  gamma: 1.0
  b_m: 16.0
  k_m: 10.0
  b_s: 64.0
  k_s: 40.0
