description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, wave variables on the position-position coupling; stiffer local loops than the defaults (k_m 100, b_m 20, k_s 400, b_s 100), with which the slave lags the slide and lifts off."
extends: base/mdof_plane.yaml
architecture: {type: scattering_pp, k_m: 100.0, b_m: 20.0, k_s: 400.0, b_s: 100.0}
