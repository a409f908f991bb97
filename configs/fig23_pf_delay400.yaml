description: "Seed figure 23 (top): plain PF with a 400-sample delay each way diverges (stable false). Soft operator (kp 10, ki 50, kd 2) stepping to 1.0 m, into the wall at 0.8 m (Ke = 200, Be = 10)."
extends: base/seed.yaml
# The seed's scenario (kp 400) only gives a bounded contact/no-contact oscillation with this delay; a
# soft operator with some integral action makes the delayed force loop grow until it leaves sim.bound.
operator:
  kp: 10.0
  ki: 50.0
  kd: 2.0
  reference:
    type: step
    amplitude: 1.0
    start: 0.5
channel:
  delay: 400
architecture:
  type: pf
