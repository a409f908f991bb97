description: "Issue 7: plain PP over the same delay trace as channel_trace_two_layer_pp.yaml, for comparison."
extends: pp_contact_sine_delay10.yaml
channel:
  jitter: {type: trace, file: data/delay_trace.txt}
