"""The names of the signals the engine records, in the order of its tables (what the recorder and the
figures need of the loop, without importing it).

``BASE_SIGNALS`` are the rows of the engine's base table, recorded by every run (contract, docs/contract.md):
positions [m], velocities [m/s], forces [N]. ``MEASURED_SIGNALS`` are the rows of the measured table, recorded
when a side's sensors are not ideal: what the controllers saw (measured position, estimated velocity and
acceleration, measured force) of the master, then of the slave.
"""
from __future__ import annotations

__all__ = ["BASE_SIGNALS", "MEASURED_SIGNALS"]

#: Signals every run records (contract), in the order of the engine's base table.
BASE_SIGNALS = ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s")
#: Extra signals when a side's sensors are not ideal, in the order of the engine's measured table.
MEASURED_SIGNALS = ("x_m_meas", "v_m_est", "a_m_est", "f_h_meas", "x_s_meas", "v_s_est", "a_s_est", "f_e_meas")
