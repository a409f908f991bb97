description: "Issue 7 comparison: pp_contact_sine_delay10 (pp) over the bad channel of base/bad_channel.yaml (delay 10 + jitter up to 8 samples, reordering, 30 % loss)."
extends: [pp_contact_sine_delay10.yaml, base/bad_channel.yaml]
