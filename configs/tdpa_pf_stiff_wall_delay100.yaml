description: "Time-domain passivity (two-port PO/PC, predictive controller) on the position-force coupling of tdpa_off_pf_stiff_wall_delay100: same stiff wall (Ke = 3000 N/m), 100-sample delay, constant 10 N push. The bouncing dies out; the predictive controller lets each port's output exceed the other side's delayed input by a measured ~1 J over the run (max_port_violation)."
extends: tdpa_off_pf_stiff_wall_delay100.yaml
architecture:
  type: tdpa_pf
  b_m: 10.0
  pc: predictive
