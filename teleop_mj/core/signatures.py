"""The fixed signatures of the compiled laws the engine calls (one compiled engine for every law).

Every law is an ``@njit`` function compiled for one of these; the engine takes it as a first-class function,
so adding a law never recompiles the engine. Vectors are C-contiguous float64 (:data:`~teleop_mj.jit.F8`).
"""
from __future__ import annotations

from numba import types

from teleop_mj.jit import F8

__all__ = ["EMIT", "ACT", "OPERATOR", "SENSOR"]

#: Coupling side, ``emit(k, p, s, meas, tx)``: write the packet sent at sample k into ``tx``.
EMIT = types.void(types.int64, F8, F8, F8, F8)
#: Coupling side, ``act(k, p, s, meas, rx, tau, sig)``: write the actuator force(s) [N] into ``tau`` and this
#: sample's extra signals (the side's declared ``signals``, in order) into ``sig``.
ACT = types.void(types.int64, F8, F8, F8, F8, F8, F8)
#: Operator, ``operator(k, p, s, ref, x_m, v_m) -> f_h`` [N]; ``ref`` is the world's (steps,) precomputed
#: input (reference position [m] or force profile [N]).
OPERATOR = types.float64(types.int64, F8, F8, F8, types.float64, types.float64)
#: Sensor, ``sensor(k, p, s, noise_x, noise_f, x, v, f, meas)``: write (x_hat, v_hat, a_hat, f_hat) into
#: ``meas`` from the true position x [m], velocity v [m/s] and force f [N] of sample k.
SENSOR = types.void(types.int64, F8, F8, F8, F8, types.float64, types.float64, types.float64, F8)
