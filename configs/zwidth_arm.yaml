description: "Base of the Z-width study (teleop-mj zwidth): the passive arm (0.2 kg, 5 N s/m, 300 N/m) holds its intention point 0.2 m inside a wall at 0.1 m; 6 s, 10 samples of delay; the study sweeps architecture.type, channel.delay, environment.stiffness and environment.damping."
extends: base/seed.yaml
sim:
  duration: 6.0
environment:
  type: wall
  position: 0.1
  stiffness: 500.0
  damping: 10.0
operator:
  type: arm
  mass: 0.2
  damping: 5.0
  stiffness: 300.0
  reference: {type: constant, value: 0.3}
channel:
  delay: 10
architecture:
  type: pf
