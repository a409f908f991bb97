description: "Counter-example for TDPA: the plain position-force coupling (master damping b_m = 10 N s/m, as in tdpa_pf_stiff_wall_delay100) with a 100-sample delay each way, pushed into a stiff wall (Ke = 3000 N/m) by a constant 10 N operator. The delayed force loop generates energy: the slave keeps bouncing on the wall (f_e peaks ~65 N, master at ~3 m/s) for the whole run instead of settling at 10 N."
extends: base/seed.yaml
environment:
  stiffness: 3000.0
operator:
  type: force
  profile:
    type: constant
    value: 10.0
channel:
  delay: 100
architecture:
  type: pf
  b_m: 10.0
