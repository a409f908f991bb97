description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, wave variables (b = 25 N s/m per axis) on the position-force coupling, defaults."
extends: base/mdof_plane.yaml
architecture: {type: scattering_pf}
