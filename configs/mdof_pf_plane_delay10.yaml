description: "Issue 16 comparison: phantom3 drives panda7 onto a plane, delay 10, position-force. With the full force fed back (force_gain 1) and no master damping the tip bounces off the plane under the delay; half the force and 20 N s/m of master damping keep it in contact."
extends: base/mdof_plane.yaml
architecture: {type: pf, b_m: 20.0, force_gain: 0.5}
