description: "Plain position-position coupling with the seed's 10-sample delay each way, in contact at 0.8 m."
extends: pp_contact_sine.yaml
channel:
  delay: 10
