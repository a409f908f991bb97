"""What a run is shown as (layer ``output``): the Rerun recording and live stream
(:mod:`~teleop_mj.output.recording`), the 3-D scene (:mod:`~teleop_mj.output.scene`), PNG figures
(:mod:`~teleop_mj.output.plotting`, :mod:`~teleop_mj.output.estimation_plots`).
"""
