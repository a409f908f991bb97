description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, four-channel. Its model terms take master/slave mass and damping as the nominal task-space values: damping 0 (joints undamped) and gamma 0 as in tests/test_task_space.py; with the MJCF damping and the defaults it diverges."
extends: base/mdof_plane.yaml
architecture: {type: four_channel, gamma: 0.0}
master: {damping: 0.0}
slave: {damping: 0.0}
