description: "Seed figure 19: scattering PP in free motion, 10-sample delay, wave-domain low-pass at 100 Hz (the seed gives no cutoff for this figure). Master PD = slave PD (64 N s/m, 40 N/m)."
extends: base/seed.yaml
environment:
  type: none
channel:
  delay: 10
architecture:
  type: scattering_pp
  b: 25.0
  # The reference default master PD (docs/algorithms.md §0) (16, 10) is so compliant in series with the channel that the slave
  # never reaches the wall at 0.8 m in the seed's scenario; the figures use the slave's gains on both sides.
  b_m: 64.0
  k_m: 40.0
  wave_filter_hz: 100.0
