"""teleop-mj: a MuJoCo-backed simulator for bilateral (force-feedback) teleoperation.

>>> import teleop_mj
>>> exp = teleop_mj.load("configs/fig03_four_channel_contact_sine.yaml", ["channel.delay=10"])
>>> result = teleop_mj.simulate(exp)
>>> result.metrics["contact_force_rmse"], result.signals["f_e"].shape
"""
from __future__ import annotations

from teleop_mj.config import Experiment, load, load_dict
from teleop_mj.errors import ConfigError, DivergenceError, InputError
from teleop_mj.sim import Result, Simulation, simulate

__version__ = "0.1.0"

__all__ = [
    "Experiment",
    "Result",
    "Simulation",
    "simulate",
    "load",
    "load_dict",
    "ConfigError",
    "InputError",
    "DivergenceError",
    "__version__",
]
