"""The fixed signatures of the compiled laws the engine calls (one compiled engine for every law).

Every law is an ``@njit`` function compiled for one of these; the engine takes it as a first-class function,
so adding a law never recompiles the engine. A law sees the arrays of every world, shaped (worlds, n)
(C-contiguous float64, :data:`F2`), and the index ``w`` of the world it computes: it reads and writes row
``w`` only (``p[w, i]``), so the engine never builds a per-world view (each costs a reference count) and
a single run is the one-world case (W = 1).
"""
from __future__ import annotations

from numba import types

__all__ = ["EMIT", "ACT", "OPERATOR", "SENSOR", "F2", "F3"]

#: (worlds, n) and (worlds, m, n) C-contiguous float64 arrays.
F2 = types.float64[:, ::1]
F3 = types.float64[:, :, ::1]

#: Coupling side, ``emit(k, w, p, s, meas, tx)``: write the packet world w sends at sample k into ``tx[w]``.
EMIT = types.void(types.int64, types.int64, F2, F2, F2, F2)
#: Coupling side, ``act(k, w, p, s, meas, rx, tau, sig)``: write world w's actuator force(s) [N] into
#: ``tau[w]`` and this sample's extra signals (the side's declared ``signals``, in order) into ``sig[w]``.
ACT = types.void(types.int64, types.int64, F2, F2, F2, F2, F2, F2)
#: Operator, ``operator(k, w, p, s, ref, x_m, v_m, f_h)``: write world w's operator force [N] on each of
#: the d task axes into ``f_h[w]`` (W, d), from the true master position ``x_m[w]`` [m] and velocity
#: ``v_m[w]`` [m/s] (W, d); ``ref[w]`` is world w's (d, steps) precomputed input (reference position [m] or
#: force profile [N], one row per axis; (d, 0) when the law needs none). A scalar law of the 1-DoF form
#: ports by looping ``for i in range(x_m.shape[1])`` and writing ``f_h[w, i]`` (docs/design.md, "Axes").
OPERATOR = types.void(types.int64, types.int64, F2, F2, F3, F2, F2, F2)
#: Sensor, ``sensor(k, w, p, s, noise, x, v, f, meas)``: write world w's (x_hat, v_hat, a_hat, f_hat), each
#: d axes (``meas[w]`` is (4 d,): x[0:d], v[d:2d], a[2d:3d], f[3d:4d]), from the true position x [m],
#: velocity v [m/s] and force f [N] of sample k, each (W, d); ``noise[w]`` is (2 d, steps|0): position [m]
#: noise of axes 0..d-1, then force [N] noise of axes 0..d-1.
SENSOR = types.void(types.int64, types.int64, F2, F2, F3, F2, F2, F2, F2)
