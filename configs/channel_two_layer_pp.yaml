description: "Issue 7 comparison: fig32_two_layer_pp_contact_sine (two_layer_pp) over the bad channel of base/bad_channel.yaml (delay 10 + jitter up to 8 samples, reordering, 30 % loss)."
extends: [fig32_two_layer_pp_contact_sine.yaml, base/bad_channel.yaml]
