"""The simulation core (layer ``core``): plant, channel, sensors, operator, metrics, progress, resources and
the signal table (:mod:`~teleop_mj.core.signals`). The loop (:mod:`teleop_mj.sim`) and the couplings
(:mod:`teleop_mj.architectures`) belong to this layer too. Core never imports analysis, output, io, apps
or the CLI.
"""
