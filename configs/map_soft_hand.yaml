description: "Base of the README's stability maps: a soft human hand (PD on a step to 1.0 m, kp 50 N/m, kd 2 N s/m, no integral) holds the master against the wall at 0.8 m, 10 s; sweeps vary architecture.type, channel.delay and environment.stiffness."
extends: base/seed.yaml
sim:
  duration: 10.0
operator:
  type: pid
  reference: {type: step, amplitude: 1.0, start: 0.5}
  kp: 50.0
  ki: 0.0
  kd: 2.0
channel:
  delay: 10
architecture:
  type: pp
