description: "Seed figure 15: scattering PF in contact with the wall at 0.8 m (Ke = 200, Be = 10), 10-sample delay, wave-domain low-pass at 10 Hz."
extends: base/seed.yaml
channel:
  delay: 10
architecture:
  type: scattering_pf
  b: 25.0
  wave_filter_hz: 10.0
