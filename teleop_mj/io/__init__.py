"""Files (layer ``io``): the run directory written and read in one place (:mod:`~teleop_mj.io.run_dir`),
measured logs (:mod:`~teleop_mj.io.logs`), output folders, staging and locks (:mod:`~teleop_mj.io.outputs`).
"""
