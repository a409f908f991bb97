description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, TDPA (predictive) on the position-position coupling, defaults."
extends: base/mdof_plane.yaml
architecture: {type: tdpa_pp}
