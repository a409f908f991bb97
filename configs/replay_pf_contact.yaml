description: "Replay: the operator force of pf_contact_sine recorded at 100 Hz (configs/data, a CSV t,f_h) applied open loop to the plain PF coupling, resampled to 1 kHz by linear interpolation; 10 s."
extends: base/seed.yaml
sim:
  duration: 10.0
operator:
  type: replay
  file: data/f_h_pf_contact_sine_100hz.csv
  signal: f_h
architecture:
  type: pf
