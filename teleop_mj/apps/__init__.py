"""Jobs built from the layers below (layer ``apps``): the gallery (:mod:`~teleop_mj.apps.gallery`), the
sweeps (:mod:`teleop_mj.apps.sweep`) and the motor estimation / identification jobs
(:mod:`~teleop_mj.apps.motor_estimate`, :mod:`~teleop_mj.apps.motor_identify`). Library code: they never
parse command-line arguments.
"""
