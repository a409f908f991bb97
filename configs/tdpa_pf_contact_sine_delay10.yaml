description: "Time-domain passivity on the position-force coupling with the seed's 10-sample delay, in contact at 0.8 m (compare pf_contact_sine_delay10). The master gets damping b_m = 10 N s/m: PF's master port carries only the reflected wall force, so without it the slave would get no energy budget to move in free space."
extends: base/seed.yaml
channel:
  delay: 10
architecture:
  type: tdpa_pf
  b_m: 10.0
