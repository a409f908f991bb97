description: "As tdpa_pf_stiff_wall_delay100 with the strict controller (a_max = 200 m/s^2): E_out of each port never exceeds the other side's E_in received (max_port_violation = 0, strict_violations = 0), at the price of a bounce of the slave that is still there at the end of the 20 s (about 0.17 m/s RMS over the last 5 s, f_e from 0 to 43 N; slowly decaying, 0.79 x the window before, so the classifier, at its 0.8 threshold, calls it settled: docs/tdpa.md)."
extends: tdpa_pf_stiff_wall_delay100.yaml
architecture:
  type: tdpa_pf
  b_m: 10.0
  pc: strict
  a_max: 200.0
