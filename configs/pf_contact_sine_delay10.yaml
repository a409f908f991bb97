description: "Plain position-force coupling with the seed's 10-sample delay each way, in contact at 0.8 m."
extends: pf_contact_sine.yaml
channel:
  delay: 10
