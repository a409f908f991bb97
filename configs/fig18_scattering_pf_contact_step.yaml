description: "Seed figure 18: scattering PF in contact at 0.8 m with a unit step reference, the operator's integral action removed (ki = 0), 10-sample delay, no wave filter."
extends: base/seed.yaml
sim:
  duration: 10.0
operator:
  ki: 0.0
  reference:
    type: step
    amplitude: 1.0
    start: 0.5
channel:
  delay: 10
architecture:
  type: scattering_pf
  b: 25.0
