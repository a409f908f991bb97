description: "As tdpa_pf_stiff_wall_delay100 with the strict controller (a_max = 200 m/s^2): E_out of each port never exceeds the other side's E_in received (max_port_violation = 0, strict_violations = 0), at the price of a bounce of the slave that does not die out within the 20 s (stability: oscillating, so stable: false)."
extends: tdpa_pf_stiff_wall_delay100.yaml
architecture:
  type: tdpa_pf
  b_m: 10.0
  pc: strict
  a_max: 200.0
