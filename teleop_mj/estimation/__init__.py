"""Velocity and acceleration estimation (layer ``estimation``: imports only config, errors and
:mod:`teleop_mj.jit`).

:mod:`~teleop_mj.estimation.online`: the in-loop estimators (Kalman filter and predictor, their steady
state, backward differences with a low-pass) as compiled step kernels, the one form the loop's sensors and
:func:`~teleop_mj.estimation.estimators.make_estimator` use. :mod:`~teleop_mj.estimation.estimators`: the
model, the batch forms (filterpy's Kalman pass, RTS smoother, Euler + LPF) and the in-loop wrappers.
"""
