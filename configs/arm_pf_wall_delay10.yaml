description: "A passive arm (hand holding a stylus: 0.2 kg, 5 N s/m, 300 N/m) whose intention point steps to 1.0 m pushes the master of a plain PF coupling, 10 samples of delay each way, against the wall at 0.8 m (Ke 200 N/m); 10 s."
extends: base/seed.yaml
sim:
  duration: 10.0
operator:
  type: arm
  mass: 0.2
  damping: 5.0
  stiffness: 300.0
  reference: {type: step, amplitude: 1.0, start: 0.5}
channel:
  delay: 10
architecture:
  type: pf
