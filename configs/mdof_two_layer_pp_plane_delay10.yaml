description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, two-layer tanks on the position-position coupling, defaults."
extends: base/mdof_plane.yaml
architecture: {type: two_layer_pp}
