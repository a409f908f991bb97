description: "Model-mediated teleoperation: the slave estimates the wall, the master renders it; 100-sample delay each way, in contact at 0.8 m."
extends: base/seed.yaml
channel:
  delay: 100
architecture:
  type: mmt
