description: "Time-domain passivity on the position-position coupling, stiff wall (Ke = 3000 N/m) and a 100-sample delay each way, seed operator tracking the unit sine. The slave's controller gets at most the energy the master port took in 100 samples earlier, so the slave lags and presses more gently than plain pp."
extends: base/seed.yaml
environment:
  stiffness: 3000.0
channel:
  delay: 100
architecture:
  type: tdpa_pp
