description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, two-layer tanks on the position-force coupling; a quarter of the force fed back (with 0.5 or 1 the tip bounces off the plane: the PF has no master damping here)."
extends: base/mdof_plane.yaml
architecture: {type: two_layer_pf, force_gain: 0.25}
