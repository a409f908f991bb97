"""teleop-mj: a MuJoCo-backed simulator for bilateral (force-feedback) teleoperation."""
from __future__ import annotations

__version__ = "0.1.0"
