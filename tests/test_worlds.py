"""Many worlds in one MuJoCo model (teleop_mj.core.worlds): each world is its single run, and independent.

The reference for every world is its own single run (:func:`teleop_mj.core.loop.simulate`, one model per
experiment), computed independently here.

* Worlds whose environment MuJoCo does not constrain (a spring environment, free motion) are bit-identical
  to their single runs, with different delays, stiffnesses, masses, channels, sensors and seeds.
* Worlds pressing on walls are bit-identical to their single runs too: each world's wall is solved by itself
  (its own constraint island), and the scene starts MuJoCo's constraint solver cold (``warmstart``
  disabled in models/teleop/scene.xml). With a warm start MuJoCo would choose the starting point (the last
  step's acceleration or the unconstrained one) by one cost summed over the whole model, so a world could
  start elsewhere than in its own model and end an ulp away, which chaotic runs (the two-layer and TDPA
  PF couplings on walls) amplify to percents.
* A world that diverges stops where its single run stops; the others go on, unchanged.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core import plant, worlds
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import simulate
from conftest import CONFIGS

BASE = {"pp": "pp_contact_sine", "four_channel": "fig03_four_channel_contact_sine"}


def load(arch: str, *overrides: str) -> config.Experiment:
    return config.load(CONFIGS / f"{BASE[arch]}.yaml", list(overrides))


def assert_same(world, single, *, exact: bool = True, rtol: float = 0.0) -> None:
    """World and single run: same reason, same signal names; signals equal (exact) or within ``rtol`` of
    each signal's largest magnitude; metrics equal (exact) or the same stability class."""
    assert world.reason == single.reason
    assert set(world.signals) == set(single.signals)
    for name, ref in single.signals.items():
        if exact:
            np.testing.assert_array_equal(world.signals[name], ref, err_msg=name)
        else:
            scale = max(float(np.max(np.abs(ref))), 1e-300)
            np.testing.assert_allclose(world.signals[name], ref, rtol=0, atol=rtol * scale, err_msg=name)
    metrics = {k: v for k, v in single.metrics.items() if k != "us_per_step"}
    if exact:
        got = {k: world.metrics[k] for k in metrics}
        assert got == metrics or all(got[k] == v or (v != v and got[k] != got[k]) for k, v in metrics.items())
    else:
        assert world.metrics["stability"] == single.metrics["stability"]
        assert world.metrics["steps"] == single.metrics["steps"]


SPRING = ("sim.duration=1.5", "environment.type=spring")


@pytest.mark.parametrize("arch", ["pp", "four_channel"])
def test_unconstrained_worlds_are_their_single_runs_bit_for_bit(arch):
    exps = [load(arch, *SPRING, f"environment.stiffness={k}", f"channel.delay={d}", f"slave.mass={m}",
                 f"master.damping={b}")
            for k, d, m, b in ((200.0, 0, 2.0, 5.0), (900.0, 7, 2.5, 5.0), (1600.0, 25, 1.2, 8.0))]
    exps.append(load(arch, "sim.duration=1.5", "environment.type=none", "channel.delay=3"))
    results = worlds.simulate_worlds(exps)
    assert len(results) == len(exps)
    for e, r in zip(exps, results):
        assert r.experiment is e
        assert_same(r, simulate(e))
    # the worlds really differ (a runner that gave every world world 0's trace would fail above; this says so)
    assert not np.array_equal(results[0].signals["x_s"], results[1].signals["x_s"])


def test_mixed_channels_and_sensors_pad_per_world():
    """A lossy jittery line, a noisy Kalman-filtered sensor and an ideal world side by side: the engine's
    per-world rows are padded to the widest, and every world is still its single run."""
    spring = ("sim.duration=1", "environment.type=spring", "environment.stiffness=500")
    exps = [config.load(CONFIGS / "channel_pp.yaml", list(spring)),
            load("pp", *spring, "channel.delay=5"),
            config.load(CONFIGS / "channel_pp.yaml", [*spring, "sim.seed=3"]),
            load("pp", *spring, "sensors.master.position_noise=1e-4", "sensors.master.estimator.type=kf")]
    results = worlds.simulate_worlds(exps)
    for e, r in zip(exps, results):
        assert_same(r, simulate(e))
    # what each world records is its own: the lossy line's ages, the noisy sensor's measurements
    assert "channel_ms_age" in results[0].signals and "channel_ms_age" not in results[1].signals
    assert "x_m_meas" in results[3].signals and "x_m_meas" not in results[1].signals
    assert not np.array_equal(results[0].signals["channel_ms_age"], results[2].signals["channel_ms_age"])  # seeds


def test_one_world_at_its_wall_is_its_single_run_bit_for_bit():
    e = load("four_channel", "sim.duration=3")  # in contact from about 1.5 s
    (r,) = worlds.simulate_worlds([e])
    single = simulate(e)
    assert single.metrics["contact_samples"] > 500
    assert_same(r, single)


@pytest.mark.parametrize("arch", ["pp", "four_channel"])
def test_worlds_at_their_walls_are_their_single_runs_bit_for_bit(arch):
    exps = [load(arch, "sim.duration=4", f"environment.stiffness={200 + 700 * i}", f"channel.delay={2 * i}")
            for i in range(4)]
    for e, r in zip(exps, worlds.simulate_worlds(exps)):
        single = simulate(e)
        assert single.metrics["contact_samples"] > 500
        assert_same(r, single)


def test_chaotic_worlds_at_their_walls_are_their_single_runs_bit_for_bit():
    """Two-layer PF with small tanks on walls under long delays: its saturation decisions amplify any ulp,
    so these rows differed by up to 13 % in contact-force RMSE while MuJoCo's solver started warm (its
    starting point chosen over the whole model); started cold, every world is its single run."""
    exps = [config.load(CONFIGS / "map_soft_hand.yaml",
                        ["architecture.type=two_layer_pf", "architecture.h_m0=5.0", "architecture.h_s0=5.0",
                         "sim.duration=6", f"channel.delay={d}", f"environment.stiffness={k}"])
            for d, k in ((29, 1683.8383838383838), (9, 941.4141414141415), (37, 792.929292929293),
                         (33, 198.989898989899))]
    m = worlds.build_model(exps)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_WARMSTART
    for e, r in zip(exps, worlds.simulate_worlds(exps)):
        single = simulate(e)
        assert single.metrics["contact_samples"] > 500
        assert_same(r, single)


def test_a_diverging_world_stops_and_the_others_go_on_unchanged():
    # four_channel on a stiff spring with 12 samples of delay diverges within 0.3 s; the others settle
    # (their single runs say so)
    exps = [load("four_channel", *SPRING, f"environment.stiffness={k}", f"channel.delay={d}")
            for k, d in ((200.0, 0), (3800.0, 12), (500.0, 3))]
    W = worlds.Worlds(exps)
    results = W.run()
    singles = [simulate(e) for e in exps]
    assert [s.reason.split(" at ")[0] for s in singles] == ["completed", "diverged", "completed"]
    for r, s in zip(results, singles):
        assert_same(r, s)
    assert len(results[1].signals["t"]) == singles[1].metrics["steps"] < 400
    assert W.world_steps == 2 * exps[0].sim.steps + singles[1].metrics["steps"]


def test_a_diverging_world_does_not_disturb_worlds_at_their_walls():
    """The diverged world's state goes non-finite; MuJoCo still steps it, but in its own constraint
    island: the others stay within rounding of their single runs."""
    exps = [load("four_channel", "sim.duration=3", f"environment.stiffness={k}") for k in (200.0, 800.0)]
    exps.insert(1, load("four_channel", "sim.duration=3", "environment.type=spring", "environment.stiffness=3800",
                        "channel.delay=12"))
    results = worlds.simulate_worlds(exps)
    assert results[1].reason.startswith("diverged")
    for e, r in zip(exps, results):
        assert_same(r, simulate(e))


def test_the_model_holds_independent_copies_of_the_single_runs_model():
    exps = [load("pp", f"environment.stiffness={k}", f"slave.mass={m}", f"slave.damping={b}")
            for k, m, b in ((200.0, 2.0, 10.0), (3000.0, 1.1, 4.0))]
    exps.append(load("pp", "environment.type=none", "master.mass=0.7"))
    m = worlds.build_model(exps)
    assert not plant.can_collide(m)  # no geom of any world can touch another's
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET
    assert m.nv == 2 * len(exps) and m.nu == 3 * len(exps) and m.nsensor == len(exps)
    # physics only: nothing MuJoCo would place in space each step, and no sensor stage (f_e is read from
    # qfrc_constraint, tests/test_plant.py)
    assert m.ngeom == m.nsite == m.nlight == 0 and m.nbody == 1 + 2 * len(exps)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
    index = worlds.world_index(m, len(exps))
    assert len({tuple(row) for row in index[:, :4]}) == len(exps)
    for i, e in enumerate(exps):
        one = plant.build_model(e)
        p = worlds.prefix(i)
        for name in ("master", "slave"):
            assert m.body(p + name).mass == one.body(name).mass
        for name in ("x_m", "x_s"):
            a, b = m.joint(p + name), one.joint(name)
            np.testing.assert_array_equal(a.range, b.range)
            np.testing.assert_array_equal(a.solref, b.solref)
            np.testing.assert_array_equal(a.solimp, b.solimp)
            assert m.dof_damping[m.jnt_dofadr[a.id]] == one.dof_damping[one.jnt_dofadr[b.id]]
            assert m.dof_invweight0[m.jnt_dofadr[a.id]] == one.dof_invweight0[one.jnt_dofadr[b.id]]
        # the world's wall acts on its own slave only: its f_e sensor reads its own x_s limit
        assert m.sensor(p + "f_e").objid[0] == m.joint(p + "x_s").id
        for field in ("timestep", "integrator", "tolerance", "iterations", "solver", "cone"):
            assert getattr(m.opt, field) == getattr(one.opt, field), field
        # the same flags, but the sensor stage: the engine reads f_e from qfrc_constraint (not under RK4)
        sensor = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        assert m.opt.disableflags & ~sensor == one.opt.disableflags & ~sensor
        assert bool(m.opt.disableflags & sensor) == (e.sim.integrator != "rk4")
        np.testing.assert_array_equal(m.opt.gravity, one.opt.gravity)


@pytest.mark.parametrize("key, value, message", [
    ("sim.dt", "0.002", "sim.dt"),
    ("sim.duration", "2.0", "sim.duration"),
    ("sim.integrator", "euler", "sim.integrator"),
    ("sim.force_bound", "1000.0", "sim.force_bound"),
])
def test_worlds_refuse_what_they_cannot_share(key, value, message):
    exps = [load("pp", "sim.duration=1"), load("pp", "sim.duration=1", f"{key}={value}")]
    with pytest.raises(ConfigError) as err:
        worlds.Worlds(exps)
    assert str(err.value).startswith(f"{message}: worlds of one model must share it")
    assert "world 1" in str(err.value) and "\n" not in str(err.value)


def test_worlds_refuse_mixed_architectures_and_nothing():
    with pytest.raises(ConfigError, match="^architecture.type: "):
        worlds.Worlds([load("pp", "sim.duration=1"), load("four_channel", "sim.duration=1")])
    with pytest.raises(ConfigError, match="at least one"):
        worlds.Worlds([])


def test_worlds_beyond_a_tile_are_several_models_with_the_same_results():
    """More experiments than ``tile`` are stepped as several models (core.worlds.TILE): the rows are those of
    one model holding them all (worlds off their walls: bit for bit), and the loop counts every world."""
    exps = [load("pp", "sim.duration=1", "environment.type=spring", f"environment.stiffness={k}",
                 f"channel.delay={d}") for k, d in ((200.0, 0), (800.0, 7), (1500.0, 3), (300.0, 12), (900.0, 1))]
    one = worlds.Worlds(exps)
    tiled = worlds.Worlds(exps, tile=2)
    assert len(one.tiles) == 1 and [t[0] for t in tiled.tiles] == [0, 2, 4]
    assert [t[1].nu for t in tiled.tiles] == [6, 6, 3]
    for a, b in zip(one.run(), tiled.run()):
        for key in ("x_m", "x_s", "f_h", "f_e", "tau_m", "tau_s"):
            assert a.signals[key].tobytes() == b.signals[key].tobytes(), key
        assert a.metrics["stability"] == b.metrics["stability"]
    assert tiled.world_steps == one.world_steps == len(exps) * exps[0].sim.steps
