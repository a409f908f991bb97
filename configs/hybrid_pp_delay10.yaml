# The reference PP with a 10-sample (10 ms) delay each way, exp(-jwT) on the four channels.
description: "Hybrid analysis: the reference position-position with a 10-sample delay each way."
extends: hybrid_pp.yaml
name: hybrid_pp_delay10
channel:
  delay: 10
