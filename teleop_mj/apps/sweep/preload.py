"""What the sweep's fork server loads before it forks any worker (:class:`~teleop_mj.apps.sweep.backends.LocalPool`).

Importing this module loads the compiled engine (:func:`teleop_mj.core.engine.run_block`) from the disk
cache (or compiles it once): every worker forked from the server then starts with the engine's machine
code in memory, where each would otherwise load it again (0.27 s here). A module of its own because the
fork server's preload list names modules; nothing else imports it.
"""
from __future__ import annotations

from teleop_mj.core import engine

engine.prepare()
