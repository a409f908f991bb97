description: "Issue 7 comparison: fig03_four_channel_contact_sine (four_channel) over the bad channel of base/bad_channel.yaml (delay 10 + jitter up to 8 samples, reordering, 30 % loss)."
extends: [fig03_four_channel_contact_sine.yaml, base/bad_channel.yaml]
