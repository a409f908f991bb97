"""The compiled step loop: operator, sensors, coupling, channel and MuJoCo, for W worlds, in one kernel call.

One call of :func:`run_block` advances samples ``k0 .. k1-1`` of every world; Python runs once per block
(4096 samples), never per sample. Per sample k and world w, each quantity on d task axes (all forces held
over [k, k+1), docs/algorithms.md §0; docs/design.md, "Axes" and "Articulated devices")::

    mj_step1    MJCF devices only (``split``): positions, transmissions and velocities of the state at k
    x, v        <- the world's d axes: qpos / qvel of the 1-DoF slides, or the task actuators'
                   actuator_length / actuator_velocity
    f_h         <- operator(k, x_m, v_m)                              (OPERATOR law)
    meas_m/s    <- sensor(k, x, v, f): noise, quantisation, estimator  (SENSOR law)
    tx          <- coupling emit_m / emit_s                            (spec.EMIT)
    rx          <- channel: the packets due at k (constant delay, or the precomputed network schedule)
    tau_m/s     <- coupling act_m / act_s                              (spec.ACT)
    ctrl        <- tau_m, tau_s, f_h; qfrc_applied <- -f_env for a force/spring environment (1-DoF)
    q, J^T tau  recorded for MJCF devices (from MuJoCo's actuator_moment of step1)
    mj_step     (all worlds at once: they are bodies of one MuJoCo model), nstep times
                (``split``: mj_step2, then nstep - 1 mj_step)
    f_e         <- the world's environment force (+ f_env); record row k; stop a world that left its bounds

MuJoCo's ``mj_step`` (and ``mj_step1`` / ``mj_step2``) is called from inside the kernel through its C
address (:func:`mj_step_address`),
so the loop never returns to Python between samples. The laws are passed as first-class functions of fixed
signatures, so one compiled engine serves every architecture, operator and sensor, and the disk cache
(:mod:`teleop_mj.jit`) keeps it between processes.
"""
from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from teleop_mj.jit import F8, I8, njit, ready
from teleop_mj.core.signatures import ACT, EMIT, OPERATOR, SENSOR

__all__ = ["run_block", "prepare", "mj_step_address", "network_schedule", "CHANNEL_CONSTANT",
           "CHANNEL_SCHEDULE", "INDEX_FIELDS", "BOUND_OK", "BOUND_POSITION_M", "BOUND_POSITION_S",
           "BOUND_FORCE_M", "BOUND_FORCE_S"]

#: Fields of the engine's (W, 8, d) int64 index table: MjData addresses of each world's quantities, per
#: task axis (x in ``xsrc``, v in ``vsrc``, tau_m, tau_s, f_h in ``ctrl``, f_e in ``fsrc``: sensordata or qfrc_constraint).
INDEX_FIELDS = ("qpos_m", "qpos_s", "dof_m", "dof_s", "tau_m", "tau_s", "f_h", "f_e")
#: Channel kinds: a constant delay (``delay`` samples), or a precomputed schedule (``ptr``/``src``).
CHANNEL_CONSTANT, CHANNEL_SCHEDULE = 0, 1
#: Why a world stopped (the engine's ``status`` codes; 0 while it runs or when it completed).
BOUND_OK, BOUND_POSITION_M, BOUND_POSITION_S, BOUND_FORCE_M, BOUND_FORCE_S = 0, 1, 2, 3, 4


def mj_step_address(name: str = "mj_step") -> int:
    """The C address of ``mj_step`` (or ``mj_step1`` / ``mj_step2``: ``name``), each
    ``void(const mjModel*, mjData*)``, in the MuJoCo library the bindings load."""
    here = os.path.dirname(mujoco.__file__)
    libs = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                  + glob.glob(os.path.join(here, "mujoco.dll")))
    if not libs:
        raise RuntimeError(f"the MuJoCo shared library was not found beside {mujoco.__file__}")
    return ctypes.cast(getattr(ctypes.CDLL(libs[0]), name), ctypes.c_void_p).value


@intrinsic
def _call_mj_step(typingctx, fn, model, data):
    """Call ``mj_step`` at address ``fn`` on the raw ``mjModel*`` / ``mjData*`` (all int64)."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(callee, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _prefetch(typingctx, array, flat):
    """Ask the CPU to bring element ``flat`` (C order) of ``array`` into the cache (``llvm.prefetch``: a
    read, kept in every level); no effect on the values."""
    sig = types.void(array, types.intp)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(builder.gep(ary.data, [args[1]]), i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


@njit(_nrt=False)
def _deliver(k, slot, w, kind, delay, ptr, src, ring, last, have, tx, rx, idle, summed, lost, hold):
    """One direction of the channel of world w at sample k: store ``tx[w]`` (sent at k), write into ``rx[w]``
    what is due.

    ``ring[:, w]`` (R, P) holds world w's packets of the last R samples at row seq % R; the ring is laid out
    (R, worlds, P) so that one sample's writes of every world are contiguous, and ``slot`` = k % R is the
    same for every world (the rings are padded to one R; computed once per sample). Constant delay d (d < R):
    the packet sent at k - d, ``idle[w]`` before. Schedule: ``src[w, ptr[w, k]:ptr[w, k+1]]`` are the fresh
    packets due at k (ascending seq; stale ones already removed); they merge field by field (``summed``
    fields add in seq order, the others take the newest); none: ``hold`` re-delivers ``last[w]`` with its
    summed fields zeroed (``have[w]`` once something arrived), else ``idle[w]``. Whole arrays and an index,
    never per-world views (each would cost a reference count per call).
    """
    R = ring.shape[0]
    P = tx.shape[1]
    if kind[w] == CHANNEL_CONSTANT:
        d = delay[w]
        for j in range(P):
            ring[slot, w, j] = tx[w, j]
        # the row the next sample writes was last written R samples ago: fetched now, like the next read
        _prefetch(ring, ((slot + 1 if slot + 1 < R else 0) * ring.shape[1] + w) * P)
        if k >= d:
            i = slot - d  # (k - d) % R without a division: 0 <= d < R
            if i < 0:
                i += R
            for j in range(P):
                rx[w, j] = ring[i, w, j]
            # The packet due at k + 1 was written d - 1 samples ago, its line long evicted when worlds of
            # different delays read rows far apart: fetched now, it is in the cache when the next sample
            # reads it (with the write-row prefetch above: 0.80 -> 0.66 us per world-step over 128 worlds
            # of delays 0..400, docs/design.md "The channel is data").
            i = i + 1 if i + 1 < R else 0
            _prefetch(ring, (i * ring.shape[1] + w) * P)
        else:
            for j in range(P):
                rx[w, j] = idle[w, j]
        return
    if not lost[w, k]:
        for j in range(P):
            ring[slot, w, j] = tx[w, j]
    i0 = ptr[w, k]
    i1 = ptr[w, k + 1]
    if i1 > i0:
        newest = src[w, i1 - 1] % R
        for j in range(P):
            if summed[j] != 0.0:
                acc = 0.0
                for i in range(i0, i1):
                    acc += ring[src[w, i] % R, w, j]
                last[w, j] = acc
            else:
                last[w, j] = ring[newest, w, j]
            rx[w, j] = last[w, j]
        have[w] = 1
    elif hold and have[w]:
        for j in range(P):
            if summed[j] != 0.0:
                last[w, j] = 0.0
            rx[w, j] = last[w, j]
    else:
        for j in range(P):
            rx[w, j] = idle[w, j]


F2 = types.float64[:, ::1]
F3 = types.float64[:, :, ::1]
I2 = types.int64[:, ::1]
I3 = types.int64[:, :, ::1]
I4 = types.int32[::1]
_EMIT_T = types.FunctionType(EMIT)
_ACT_T = types.FunctionType(ACT)
_OP_T = types.FunctionType(OPERATOR)
_SEN_T = types.FunctionType(SENSOR)
_U1 = types.uint8[::1]
_U2 = types.uint8[:, ::1]

_ENGINE_SIG = types.int64(
    types.int64, types.int64,                               # k0, k1
    types.int64, types.int64, types.int64,                  # mj_step, mj_step1, mj_step2 addresses
    types.int64, types.int64, types.int64, types.int64,     # mjModel*, mjData*, nstep, split (0/1)
    F8, F8, F8, F8, F8, F8,                                 # x source, v source, ctrl, f_e source, qfrc_applied, qpos
    I3, F2,                                                 # index (W, 8, d), f_e gain (W, d)
    _OP_T, F2, F2, F3,                                      # operator law, p, s, ref (W, d, steps|0)
    _SEN_T, F2, F2, F3,                                     # master sensor law, p, s, noise (W, 2d, steps|0)
    _SEN_T, F2, F2, F3,                                     # slave sensor
    _EMIT_T, _ACT_T, F2, F2, F2,                            # master: emit, act, p, s, sig scratch (W, n_sig)
    _EMIT_T, _ACT_T, F2, F2, F2,                            # slave
    I8, I8, I2, I2, F3, F2, I8, F2, F2, _U2,                # ms line: kind, delay, ptr, src, ring (R, W, P), last, have, rx, idle, lost
    I8, I8, I2, I2, F3, F2, I8, F2, F2, _U2,                # sm line
    F8, F8, types.int64,                                    # summed_ms, summed_sm, hold (0/1)
    F2, F2, F2, F2,                                         # meas_m, meas_s (W, 4d), tx_ms, tx_sm (W, P)
    F2, F2,                                                 # tau_m, tau_s (W, d)
    F2, F2, F2, F2, F2, F2,                                 # x_m, v_m, x_s, v_s, f_h, f_e (W, d); f_e the last reading
    I8, F2, F2,                                             # env kind (W,), env (W, 3: k, b, x0), env profile (W, steps|0)
    F2, types.float64,                                      # bounds (W, 4: lo_m, hi_m, lo_s, hi_s), force bound
    F3, F3, types.int64,                                    # base table (W, 8d, steps), measured (W, 8d, steps|0), record measured
    F3, F3,                                                 # master / slave signal tables (W, n_sig, steps)
    I2, F3, F8, I4, I4, I4, I8,                             # joints: qpos addresses (W, nq), table (W, nq + nv, steps|0),
                                                            #   actuator_moment, moment_rownnz, _rowadr, _colind, dof -> row
    I8, I8, types.int64,                                    # done (W,) samples recorded (-1 running), status (W,), stop on first
)


@njit(inline="always")
def _loop(k0, k1, op_fn, sen_m, sen_s, emit_m, act_m, emit_s, act_s,
          mj, mjdata, op, sen, sides, line_ms, line_sm, merge, scratch, envt, rec, joints, run, d):
    """The body of :func:`run_block` for d task axes; the arrays come grouped in tuples (``run_block``'s
    names), so that numba can inline it (a call of more than 30 arguments is not inlined)."""
    step_fn, step1_fn, step2_fn, model_ptr, data_ptr, nstep, split = mj
    xsrc, vsrc, ctrl, fsrc, qfrc, qpos, index, fe_gain = mjdata
    op_p, op_s, op_ref = op
    sen_mp, sen_ms, noise_m, sen_sp, sen_ss, noise_s = sen
    p_m, s_m, sig_m, p_s, s_s, sig_s = sides
    kind_ms, delay_ms, ptr_ms, src_ms, ring_ms, last_ms, have_ms, rx_s, idle_ms, lost_ms = line_ms
    kind_sm, delay_sm, ptr_sm, src_sm, ring_sm, last_sm, have_sm, rx_m, idle_sm, lost_sm = line_sm
    summed_ms, summed_sm, hold = merge
    meas_m, meas_s, tx_ms, tx_sm, tau_m, tau_s, x_m, v_m, x_s, v_s, f_h, f_e = scratch
    env_kind, env, env_prof, bounds, force_bound = envt
    base, measured, record_measured, tab_m, tab_s = rec
    qadr, tab_q, moment, mom_nnz, mom_adr, mom_col, dof_row = joints
    done, status, stop_on_first = run

    W = index.shape[0]
    n_sig_m = sig_m.shape[1]
    n_sig_s = sig_s.shape[1]
    n_q = qadr.shape[1]
    rec_q = tab_q.shape[2] > 0
    R_ms = ring_ms.shape[0]
    R_sm = ring_sm.shape[0]
    for k in range(k0, k1):
        slot_ms = k % R_ms
        slot_sm = k % R_sm
        if split:
            _call_mj_step(step1_fn, model_ptr, data_ptr)
        for w in range(W):
            if done[w] >= 0:
                continue
            if w + 1 < W:
                # the next world's rows of the run-length tables are one cache line each, far apart (a
                # row is a whole run): fetched while this world computes (over many worlds MuJoCo's
                # step evicts them between samples)
                for j in range(base.shape[1]):
                    _prefetch(base, ((w + 1) * base.shape[1] + j) * base.shape[2] + k)
                for j in range(n_sig_m):
                    _prefetch(tab_m, ((w + 1) * n_sig_m + j) * tab_m.shape[2] + k)
                for j in range(n_sig_s):
                    _prefetch(tab_s, ((w + 1) * n_sig_s + j) * tab_s.shape[2] + k)
                if op_ref.shape[2] > 0:
                    _prefetch(op_ref, (w + 1) * op_ref.shape[1] * op_ref.shape[2] + k)
            for i in range(d):
                x_m[w, i] = xsrc[index[w, 0, i]]
                x_s[w, i] = xsrc[index[w, 1, i]]
                v_m[w, i] = vsrc[index[w, 2, i]]
                v_s[w, i] = vsrc[index[w, 3, i]]
            op_fn(k, w, op_p, op_s, op_ref, x_m, v_m, f_h)
            sen_m(k, w, sen_mp, sen_ms, noise_m, x_m, v_m, f_h, meas_m)
            sen_s(k, w, sen_sp, sen_ss, noise_s, x_s, v_s, f_e, meas_s)
            if record_measured:
                for j in range(4 * d):
                    measured[w, j, k] = meas_m[w, j]
                    measured[w, 4 * d + j, k] = meas_s[w, j]
            emit_m(k, w, p_m, s_m, meas_m, tx_ms)
            emit_s(k, w, p_s, s_s, meas_s, tx_sm)
            _deliver(k, slot_ms, w, kind_ms, delay_ms, ptr_ms, src_ms, ring_ms, last_ms, have_ms, tx_ms, rx_s, idle_ms,
                     summed_ms, lost_ms, hold)
            _deliver(k, slot_sm, w, kind_sm, delay_sm, ptr_sm, src_sm, ring_sm, last_sm, have_sm, tx_sm, rx_m, idle_sm,
                     summed_sm, lost_sm, hold)
            act_m(k, w, p_m, s_m, meas_m, rx_m, tau_m, sig_m)
            act_s(k, w, p_s, s_s, meas_s, rx_s, tau_s, sig_s)
            for i in range(d):
                ctrl[index[w, 4, i]] = tau_m[w, i]
                ctrl[index[w, 5, i]] = tau_s[w, i]
                ctrl[index[w, 6, i]] = f_h[w, i]
            if env_kind[w] != 0:
                # exogenous (and, for a spring, state-feedback) environment force, held over the sample (1-DoF)
                # qfrc_applied keeps -f_env over the step (MuJoCo only reads it): f_e adds it back below
                qfrc[index[w, 3, 0]] = -(env_prof[w, k] + env[w, 0] * (x_s[w, 0] - env[w, 2]) + env[w, 1] * v_s[w, 0])
            for i in range(d):
                base[w, i, k] = x_m[w, i]
                base[w, d + i, k] = x_s[w, i]
                base[w, 2 * d + i, k] = v_m[w, i]
                base[w, 3 * d + i, k] = v_s[w, i]
                base[w, 4 * d + i, k] = f_h[w, i]
                base[w, 6 * d + i, k] = tau_m[w, i]
                base[w, 7 * d + i, k] = tau_s[w, i]
            for j in range(n_sig_m):
                tab_m[w, j, k] = sig_m[w, j]
            for j in range(n_sig_s):
                tab_s[w, j, k] = sig_s[w, j]
            if rec_q:
                for j in range(n_q):
                    tab_q[w, j, k] = qpos[qadr[w, j]]
                for j in range(n_q, tab_q.shape[1]):
                    tab_q[w, j, k] = 0.0
                # joint torques of the task actuators, J^T tau: MuJoCo's own moments (mj_step1's transmission)
                for side in range(2):
                    tau = tau_m if side == 0 else tau_s
                    for i in range(d):
                        a = index[w, 4 + side, i]
                        r0 = mom_adr[a]
                        for j in range(mom_nnz[a]):
                            row = dof_row[mom_col[r0 + j]]
                            if row >= 0:
                                tab_q[w, row, k] += moment[r0 + j] * tau[w, i]
        if split:
            _call_mj_step(step2_fn, model_ptr, data_ptr)
            for _ in range(nstep - 1):
                _call_mj_step(step_fn, model_ptr, data_ptr)
        else:
            for _ in range(nstep):
                _call_mj_step(step_fn, model_ptr, data_ptr)
        stop = False
        for w in range(W):
            if done[w] >= 0:
                continue
            for i in range(d):
                a = index[w, 7, i]
                fe = fe_gain[w, i] * fsrc[a] if a >= 0 else 0.0
                if fe == 0.0:
                    fe = 0.0  # +0.0: minus an idle constraint force is -0.0, the sensor reads +0.0
                if env_kind[w] != 0:
                    fe = fe - qfrc[index[w, 3, 0]]
                f_e[w, i] = fe
                base[w, 5 * d + i, k] = fe
            # NaN fails every comparison, so this also catches non-finite values.
            for i in range(d):
                if not (bounds[w, 0] < base[w, i, k] < bounds[w, 1]):
                    status[w] = BOUND_POSITION_M
                elif not (bounds[w, 2] < base[w, d + i, k] < bounds[w, 3]):
                    status[w] = BOUND_POSITION_S
                elif not (-force_bound < base[w, 6 * d + i, k] < force_bound):
                    status[w] = BOUND_FORCE_M
                elif not (-force_bound < base[w, 7 * d + i, k] < force_bound):
                    status[w] = BOUND_FORCE_S
                if status[w] != BOUND_OK:
                    break
            if status[w] != BOUND_OK:
                done[w] = k + 1
                stop = True
        if stop and stop_on_first:
            return k + 1
    return k1




@njit(_ENGINE_SIG, nogil=True)
def run_block(k0, k1, step_fn, step1_fn, step2_fn, model_ptr, data_ptr, nstep, split,
              xsrc, vsrc, ctrl, fsrc, qfrc, qpos, index, fe_gain,
              op_fn, op_p, op_s, op_ref,
              sen_m, sen_mp, sen_ms, noise_m, sen_s, sen_sp, sen_ss, noise_s,
              emit_m, act_m, p_m, s_m, sig_m, emit_s, act_s, p_s, s_s, sig_s,
              kind_ms, delay_ms, ptr_ms, src_ms, ring_ms, last_ms, have_ms, rx_s, idle_ms, lost_ms,
              kind_sm, delay_sm, ptr_sm, src_sm, ring_sm, last_sm, have_sm, rx_m, idle_sm, lost_sm,
              summed_ms, summed_sm, hold,
              meas_m, meas_s, tx_ms, tx_sm, tau_m, tau_s, x_m, v_m, x_s, v_s, f_h, f_e,
              env_kind, env, env_prof, bounds, force_bound,
              base, measured, record_measured, tab_m, tab_s,
              qadr, tab_q, moment, mom_nnz, mom_adr, mom_col, dof_row,
              done, status, stop_on_first):
    """Advance samples k0 .. k1-1 of every running world; returns the next sample to run (k1, or the
    sample after the one where a world stopped when ``stop_on_first``). See the module docstring.

    Per world and axis i < d, ``index[w, f, i]`` is the address of field f (:data:`INDEX_FIELDS`): x from
    ``xsrc`` and v from ``vsrc`` (qpos / qvel of the 1-DoF scene's slide joints, or the task actuators'
    ``actuator_length`` / ``actuator_velocity``), the ctrl of tau_m, tau_s, f_h, and f_e's address in ``fsrc``
    (f_e_i = ``fe_gain[w, i]`` * fsrc, 0 where the address is -1: the environment's force sensor of articulated
    devices, or minus the 1-DoF slave's constraint force, :func:`teleop_mj.core.loop.scene_wiring`). ``split`` 1 calls ``mj_step1``
    before the laws (the task positions at the current state) and ``mj_step2`` after, then ``nstep - 1``
    ``mj_step``; 0 calls ``mj_step`` nstep times after the laws (the 1-DoF scene reads qpos directly).
    """
    mj = (step_fn, step1_fn, step2_fn, model_ptr, data_ptr, nstep, split)
    mjdata = (xsrc, vsrc, ctrl, fsrc, qfrc, qpos, index, fe_gain)
    op = (op_p, op_s, op_ref)
    sen = (sen_mp, sen_ms, noise_m, sen_sp, sen_ss, noise_s)
    sides = (p_m, s_m, sig_m, p_s, s_s, sig_s)
    line_ms = (kind_ms, delay_ms, ptr_ms, src_ms, ring_ms, last_ms, have_ms, rx_s, idle_ms, lost_ms)
    line_sm = (kind_sm, delay_sm, ptr_sm, src_sm, ring_sm, last_sm, have_sm, rx_m, idle_sm, lost_sm)
    merge = (summed_ms, summed_sm, hold)
    scratch = (meas_m, meas_s, tx_ms, tx_sm, tau_m, tau_s, x_m, v_m, x_s, v_s, f_h, f_e)
    envt = (env_kind, env, env_prof, bounds, force_bound)
    rec = (base, measured, record_measured, tab_m, tab_s)
    joints = (qadr, tab_q, moment, mom_nnz, mom_adr, mom_col, dof_row)
    run = (done, status, stop_on_first)
    # Two inlined copies of the loop: the 1-DoF scene's with d = 1 a constant, so that every axis loop
    # unrolls (measured: the loop of runtime d costs ~60-90 ns more per sample at d = 1), and any d.
    if index.shape[2] == 1:
        return _loop(k0, k1, op_fn, sen_m, sen_s, emit_m, act_m, emit_s, act_s,
                     mj, mjdata, op, sen, sides, line_ms, line_sm, merge, scratch, envt, rec, joints, run, 1)
    return _loop(k0, k1, op_fn, sen_m, sen_s, emit_m, act_m, emit_s, act_s,
                 mj, mjdata, op, sen, sides, line_ms, line_sm, merge, scratch, envt, rec, joints, run, index.shape[2])


def prepare(*laws) -> None:
    """Compile (or load from the cache) the engine and the laws a run passes to it (:func:`teleop_mj.jit.ready`)."""
    ready(run_block, *laws)


@njit(types.void(I8, types.uint8[::1], I8, I8, F8), _nrt=True)  # argsort allocates
def _schedule(arrive, lost, ptr, src, age):
    """Receiver semantics of a network line (see :func:`network_schedule`), sequential by nature."""
    steps = arrive.shape[0]
    order = np.argsort(arrive * steps + np.arange(steps), kind="mergesort")  # by arrival, then seq
    last_seq = -1
    i = 0  # position in order
    n = 0  # entries written to src
    for k in range(steps):
        ptr[k] = n
        while i < steps and (lost[order[i]] or arrive[order[i]] < k):
            i += 1  # lost packets, and arrivals past the run (never due)
        newest = -1
        start = n
        while i < steps and arrive[order[i]] == k:
            seq = order[i]
            if not lost[seq]:
                if seq > last_seq:
                    src[n] = seq
                    n += 1
                if seq > newest:
                    newest = seq
            i += 1
        if n > start:
            last_seq = newest
            age[k] = k - newest
        else:
            age[k] = k - last_seq if last_seq >= 0 else -1.0
    ptr[steps] = n


def network_schedule(delays: np.ndarray, lost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which packets a network line delivers at each sample, from the per-packet delays and losses alone.

    Receiver semantics at sample k: the packets whose arrival time is k are taken; those not newer than the
    newest packet already delivered are dropped (late duplicates of old information); the rest, oldest
    first, are the fresh packets of sample k. Packet contents play no part, so the schedule is computed
    once, before the run.

    Args:
        delays: (steps,) int, the line's delay of the packet sent at k [samples] (>= 0).
        lost: (steps,) bool.

    Returns:
        ptr (steps + 1,) int64 and src (n,) int64: the fresh packets of sample k are ``src[ptr[k]:ptr[k+1]]``
        (send samples, ascending); age (steps,) float64: k minus the send sample of the packet in use at k
        (-1 before any).
    """
    steps = len(delays)
    arrive = np.arange(steps, dtype=np.int64) + np.asarray(delays, dtype=np.int64)
    ptr = np.empty(steps + 1, dtype=np.int64)
    src = np.empty(steps, dtype=np.int64)
    age = np.empty(steps)
    _schedule(arrive, np.ascontiguousarray(lost, dtype=np.uint8), ptr, src, age)
    return ptr, src[:ptr[steps]].copy(), age
