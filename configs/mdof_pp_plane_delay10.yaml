description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, position-position with equal master and slave springs (k_m = k_s = 300 N/m), so the steady push is felt in full."
extends: base/mdof_plane.yaml
architecture: {type: pp, k_m: 300.0, b_m: 10.0, k_s: 300.0, b_s: 30.0}
