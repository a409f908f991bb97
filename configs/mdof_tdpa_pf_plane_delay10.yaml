description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, TDPA on the position-force coupling; 20 N s/m of master damping gives the master port energy to pass in free motion (without it the slave gets no budget and does not move) and half the force is fed back, as mdof_pf."
extends: base/mdof_plane.yaml
architecture: {type: tdpa_pf, b_m: 20.0, force_gain: 0.5}
