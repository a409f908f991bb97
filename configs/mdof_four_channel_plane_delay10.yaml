description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, four-channel. Its model terms take master/slave mass and damping as the nominal task-space values: damping 0 (joints undamped) and gamma 0 as in tests/test_task_space.py (with the MJCF damping and the defaults it diverges); 40 N s/m of master damping and half the local force feedback (c_mf = c_sf = 0.5) damp the 7 Hz contact oscillation (about ±1 N) it keeps with b_m = 16 and no local force feedback."
extends: base/mdof_plane.yaml
architecture: {type: four_channel, gamma: 0.0, b_m: 40.0, c_mf: 0.5, c_sf: 0.5}
master: {damping: 0.0}
slave: {damping: 0.0}
