description: "Seed figure 20: scattering PP in contact with the wall at 0.8 m (Ke = 200, Be = 10), 10-sample delay, wave-domain low-pass at 10 Hz. Master PD = slave PD (64 N s/m, 40 N/m)."
extends: base/seed.yaml
channel:
  delay: 10
architecture:
  type: scattering_pp
  b: 25.0
  b_m: 64.0
  k_m: 40.0
  wave_filter_hz: 10.0
