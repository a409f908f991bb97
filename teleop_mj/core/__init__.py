"""The simulation core (layer ``core``): the run (:mod:`~teleop_mj.core.loop`), the compiled engine
(:mod:`~teleop_mj.core.engine`) and the laws' signatures, the couplings (:mod:`~teleop_mj.core.couplings`),
plant (the 1-DoF scene), task_space (MJCF devices), the articulated devices (:mod:`~teleop_mj.core.devices`) and
their geometric contact (:mod:`~teleop_mj.core.contact`), channel, sensors, operator, metrics, progress, resources
and the signal table
(:mod:`~teleop_mj.core.signals`). Core never imports analysis, output, io, apps or the CLI.
"""
