"""Velocity and acceleration estimation (layer ``estimation``: imports only config and errors).

:mod:`~teleop_mj.estimation.estimators`: Kalman filter and predictor, steady state, RTS smoother, Euler + LPF,
and the in-loop estimators the sensors use.
"""
