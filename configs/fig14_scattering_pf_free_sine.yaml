description: "Seed figure 14: scattering (wave-variable) PF in free motion, 10-sample delay, received waves low-pass filtered in the wave domain at 100 Hz."
extends: base/seed.yaml
environment:
  type: none
channel:
  delay: 10
architecture:
  type: scattering_pf
  b: 25.0
  wave_filter_hz: 100.0
