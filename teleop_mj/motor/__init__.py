"""The DC motor (layer ``motor``): its MuJoCo model and simulated logs (:mod:`~teleop_mj.motor.dc_motor`) and
its gray-box identification by LS, RLS and the gradient law (:mod:`~teleop_mj.motor.identification`).
"""
