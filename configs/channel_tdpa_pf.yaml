description: "Issue 7 comparison: tdpa_pf_contact_sine_delay10 (tdpa_pf) over the bad channel of base/bad_channel.yaml (delay 10 + jitter up to 8 samples, reordering, 30 % loss)."
extends: [tdpa_pf_contact_sine_delay10.yaml, base/bad_channel.yaml]
