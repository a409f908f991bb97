"""The one table of signals: name, unit, panel, side and meaning of every trace signal.

The recorder (Rerun entity ``plots/<panel>/<name>``, :mod:`teleop_mj.output.recording`), the figures
(panels and master/slave colours, :mod:`teleop_mj.output.plotting`) and the docs (``docs/signals.md``,
generated from :func:`markdown` and checked by ``tests/test_signals.py``) all read it; nothing derives a
signal's metadata from its name. Sign conventions: docs/algorithms.md §0 (``f_h`` pushes the master along
+x, ``f_e`` is positive when the slave pushes into the wall). The names are contract (docs/contract.md).

MJCF devices (``master.model``) record the task signals ``x_m, x_s, v_m, v_s, f_h, f_e`` (and ``x_ref``,
the measured ones, a coupling's vector signals) as (n, d) arrays, one column per task axis (also for d = 1),
and the joint-space ``tau_m, tau_s, q_m, q_s`` as (n, n_joints); the units of a task signal are those of a
position task (a ``joints`` task: rad and N m for hinges). The 1-DoF scene's signals stay (n,).

A coupling that adds a signal adds its row here; a name missing from the table is drawn in the ``other``
panel with no side (:func:`panel_of`, :func:`side_of`), and a test runs every shipped config to check
that none is missing.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Signal", "SIGNALS", "BASE_SIGNALS", "MEASURED_SIGNALS", "PANELS", "signal", "panel_of", "side_of",
           "markdown"]

#: Signals every run records (contract), in the order of the loop's per-sample row.
BASE_SIGNALS = ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s")
#: Extra signals when a side's sensors are not ideal: what the controllers saw, in the loop's row order.
MEASURED_SIGNALS = ("x_m_meas", "v_m_est", "a_m_est", "f_h_meas", "x_s_meas", "v_s_est", "a_s_est", "f_e_meas")

#: The recording's panels, in the order the blueprint shows them.
PANELS = ("position", "velocity", "force", "actuator", "acceleration", "waves", "energy", "other")


@dataclass(frozen=True)
class Signal:
    """One trace signal.

    Attributes:
        name: the key in ``trace.npz`` and the last part of the Rerun entity path.
        unit: SI unit (``1`` for a count, ``samples`` for a delay).
        panel: one of :data:`PANELS`.
        side: ``m`` (master), ``s`` (slave) or ``""`` (the channel, the reference, both ports).
        description: one line.
        when: which runs have it (``always``, ``sensors``, an architecture family, ``channel``).
    """

    name: str
    unit: str
    panel: str
    side: str
    description: str
    when: str


def _rows() -> tuple[Signal, ...]:
    S = Signal
    return (
        S("t", "s", "other", "", "sample time", "always"),
        S("x_ref", "m", "position", "", "operator's reference position (the arm's intention point)",
          "a pid, arm or x_ref replay operator"),
        S("f_arm", "N", "force", "", "the arm's force on the handle (spring, damper, intention force)", "arm"),
        S("f_int", "N", "force", "", "the arm's intention force", "arm"),
        S("E_arm", "J", "energy", "", "energy stored in the arm's spring", "arm"),
        S("E_arm_out", "J", "energy", "", "energy the arm delivered to the master so far", "arm"),
        S("x_m", "m", "position", "m", "master position", "always"),
        S("x_s", "m", "position", "s", "slave position", "always"),
        S("v_m", "m/s", "velocity", "m", "master velocity", "always"),
        S("v_s", "m/s", "velocity", "s", "slave velocity", "always"),
        S("f_h", "N", "force", "m", "operator force on the master, along +x", "always"),
        S("f_e", "N", "force", "s", "slave force on the environment, > 0 pushing into the wall", "always"),
        S("tau_m", "N", "actuator", "m", "master actuator force; MJCF devices: joint torques J^T tau [N m or N], "
          "(n, n_joints)", "always"),
        S("tau_s", "N", "actuator", "s", "slave actuator force; MJCF devices: joint torques J^T tau [N m or N], "
          "(n, n_joints)", "always"),
        S("tau_m_task", "N", "actuator", "m", "master actuator force in the task axes, (n, d)", "MJCF devices"),
        S("tau_s_task", "N", "actuator", "s", "slave actuator force in the task axes, (n, d)", "MJCF devices"),
        S("q_m", "rad", "other", "m", "master joint positions (m for a slide joint), (n, n_joints)", "MJCF devices"),
        S("q_s", "rad", "other", "s", "slave joint positions (m for a slide joint), (n, n_joints)", "MJCF devices"),
        S("x_m_meas", "m", "position", "m", "master position the controller saw", "sensors"),
        S("v_m_est", "m/s", "velocity", "m", "master velocity estimate", "sensors"),
        S("a_m_est", "m/s^2", "acceleration", "m", "master acceleration estimate", "sensors"),
        S("f_h_meas", "N", "force", "m", "operator force the controller saw", "sensors"),
        S("x_s_meas", "m", "position", "s", "slave position the controller saw", "sensors"),
        S("v_s_est", "m/s", "velocity", "s", "slave velocity estimate", "sensors"),
        S("a_s_est", "m/s^2", "acceleration", "s", "slave acceleration estimate", "sensors"),
        S("f_e_meas", "N", "force", "s", "environment force the controller saw", "sensors"),
        S("E_channel", "J", "energy", "", "energy stored in the wave channel", "scattering"),
        S("E_port_m", "J", "energy", "m", "energy into the channel at the master port (exact)", "scattering"),
        S("E_port_s", "J", "energy", "s", "energy into the channel at the slave port (exact)", "scattering"),
        S("wave_u_m", "sqrt(W)", "waves", "m", "wave sent by the master (one per task axis)", "scattering"),
        S("wave_v_m", "sqrt(W)", "waves", "m", "wave used by the master (after the filter; one per task axis)",
          "scattering"),
        S("wave_u_s", "sqrt(W)", "waves", "s", "wave used by the slave (after filter and drift correction; one per "
          "task axis)", "scattering"),
        S("wave_v_s", "sqrt(W)", "waves", "s", "wave sent by the slave (one per task axis)", "scattering"),
        S("v_sd", "m/s", "velocity", "", "slave port velocity (one per task axis)", "scattering"),
        S("v_md", "m/s", "velocity", "", "master port velocity (pp; one per task axis)", "scattering"),
        S("P_port_m", "W", "other", "m", "power into the channel at the master port (F_m times the port velocity, "
          "summed over the task axes)", "scattering"),
        S("P_port_s", "W", "other", "s", "power out of the channel at the slave port (F_s times the port velocity, "
          "summed over the task axes)", "scattering"),
        S("H_m", "J", "energy", "m", "master energy tank", "two-layer"),
        S("H_s", "J", "energy", "s", "slave energy tank", "two-layer"),
        S("tau_m_tl", "N", "actuator", "m", "master force the transparency layer asked for (one per task axis)",
          "two-layer, tdpa"),
        S("tau_s_tl", "N", "actuator", "s", "slave force the transparency layer asked for (one per task axis)",
          "two-layer, tdpa"),
        S("E_flight", "J", "energy", "", "energy in flight in the channel's packets", "two-layer"),
        S("E_delivered_m", "J", "energy", "m", "energy delivered to the master tank", "two-layer"),
        S("E_delivered_s", "J", "energy", "s", "energy delivered to the slave tank", "two-layer"),
        S("E_tlc", "J", "energy", "", "energy taken out by the tank level controller", "two-layer"),
        S("E_sent_m", "J", "energy", "m", "energy the master sent so far", "two-layer"),
        S("E_received_m", "J", "energy", "m", "energy the master accepted so far", "two-layer"),
        S("E_sent_s", "J", "energy", "s", "energy the slave sent so far", "two-layer"),
        S("E_received_s", "J", "energy", "s", "energy the slave accepted so far", "two-layer"),
        S("strict_violations_m", "samples", "other", "m", "master samples that failed the strict premise so far",
          "two-layer"),
        S("strict_violations_s", "samples", "other", "s", "slave samples that failed the strict premise so far",
          "two-layer"),
        S("strict_deficit_m", "J", "other", "m", "master tank's allowed overdraw so far (strict)", "two-layer"),
        S("strict_deficit_s", "J", "other", "s", "slave tank's allowed overdraw so far (strict)", "two-layer"),
        S("E_in_m", "J", "energy", "m", "energy into the master port", "tdpa"),
        S("E_out_m", "J", "energy", "m", "energy out of the master port", "tdpa"),
        S("E_in_s", "J", "energy", "s", "energy into the slave port", "tdpa"),
        S("E_out_s", "J", "energy", "s", "energy out of the slave port", "tdpa"),
        S("E_obs_m", "J", "energy", "m", "master passivity observer", "tdpa"),
        S("E_obs_s", "J", "energy", "s", "slave passivity observer", "tdpa"),
        S("K_wall_m", "N/m", "other", "m", "wall stiffness the master renders (0 before a model)", "mmt"),
        S("x_wall_m", "m", "position", "m", "wall position the master renders", "mmt"),
        S("K_wall_s", "N/m", "other", "s", "wall stiffness the slave estimated", "mmt"),
        S("B_wall_s", "N s/m", "other", "s", "wall damping the slave estimated", "mmt"),
        S("x_wall_s", "m", "position", "s", "wall position the slave estimated", "mmt"),
        S("E_model_m", "J", "energy", "m", "energy the operator put into the rendered model", "mmt"),
        S("x_dev", "m", "position", "", "live device's measured position (the virtual coupling's input)",
          "udp state mode"),
        S("v_dev", "m/s", "velocity", "", "live device's measured velocity", "udp state mode"),
        S("device_held", "1", "other", "", "1 where the sample held the live device's last input (no fresh packet)",
          "udp"),
        S("rt_lateness", "s", "other", "", "start of the sample minus its release in a paced run", "sim.realtime"),
        S("channel_ms_age", "samples", "other", "", "age of the packet in use, master to slave (-1: none yet)",
          "channel"),
        S("channel_sm_age", "samples", "other", "", "age of the packet in use, slave to master (-1: none yet)",
          "channel"),
    )


#: Every signal by name, in the order of the docs.
SIGNALS: dict[str, Signal] = {s.name: s for s in _rows()}


def signal(name: str) -> Signal:
    """The row of ``name``; KeyError if the table has none."""
    return SIGNALS[name]


def panel_of(name: str) -> str:
    """The panel of signal ``name`` (``other`` for a name the table does not have)."""
    row = SIGNALS.get(name)
    return row.panel if row is not None else "other"


def side_of(name: str) -> str:
    """``m``, ``s`` or ``""`` for signal ``name`` (``""`` for a name the table does not have)."""
    row = SIGNALS.get(name)
    return row.side if row is not None else ""


def markdown() -> str:
    """The table as Markdown, as ``docs/signals.md`` lists it."""
    lines = ["| signal | unit | panel | side | when | meaning |", "|---|---|---|---|---|---|"]
    for s in SIGNALS.values():
        lines.append(f"| `{s.name}` | {s.unit} | {s.panel} | {s.side or '-'} | {s.when} | {s.description} |")
    return "\n".join(lines) + "\n"
