description: "Issue 7: two-layer PP (seed figure 32 settings) over a recorded-style delay trace (data/delay_trace.txt: 10-sample base, wander, congestion spikes up to 50 samples), FIFO delivery."
extends: fig32_two_layer_pp_contact_sine.yaml
channel:
  jitter: {type: trace, file: data/delay_trace.txt}
