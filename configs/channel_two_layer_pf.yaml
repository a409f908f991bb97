description: "Issue 7 comparison: fig27_two_layer_pf_contact_sine (two_layer_pf) over the bad channel of base/bad_channel.yaml (delay 10 + jitter up to 8 samples, reordering, 30 % loss)."
extends: [fig27_two_layer_pf_contact_sine.yaml, base/bad_channel.yaml]
