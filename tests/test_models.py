"""The MJCF files: each opens on its own in MuJoCo, and contact detection is off exactly where nothing collides.

Contact detection off (``mjDSBL_CONTACT``) must not change a single bit of any trace: the scene's geoms are
visual only and the wall is a joint limit. Checked for every registered architecture, in contact.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.core.plant import MODELS_DIR, Plant, can_collide
from teleop_mj.core.loop import Simulation
from conftest import experiment

MJCF = sorted(MODELS_DIR.rglob("*.xml"))
CONTACT = mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_the_models_folder_holds_the_scene_and_its_parts():
    names = {p.relative_to(MODELS_DIR).as_posix() for p in MJCF}
    assert {"teleop/scene.xml", "teleop/master.xml", "teleop/slave.xml", "dc_motor/dc_motor.xml"} <= names


@pytest.mark.parametrize("path", MJCF, ids=lambda p: p.relative_to(MODELS_DIR).as_posix())
def test_every_mjcf_file_compiles_alone(path: Path):
    """What MuJoCo's viewer does with the file: ``MjModel.from_xml_path``, nothing from teleop_mj."""
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))


def test_the_scene_alone_has_the_names_the_plant_uses_and_the_seed_wall():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "teleop" / "scene.xml"))
    for joint in ("x_m", "x_s"):
        model.joint(joint)
    for actuator in ("tau_m", "tau_s", "f_h"):
        model.actuator(actuator)
    js = model.joint("x_s").id
    assert model.jnt_limited[js] and model.jnt_range[js][1] == 0.8  # the seed's wall
    assert model.body("wall").pos[0] == 0.8
    assert model.sensor("f_e").type == mujoco.mjtSensor.mjSENS_JOINTLIMITFRC
    assert not can_collide(model)  # every geom is visual (contype = conaffinity = 0)


def _xml(geoms: str, extra: str = "") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(f"""
<mujoco>
  <worldbody>
    <body name="a"><freejoint/>{geoms.split('|')[0]}</body>
    <body name="b" pos="0 0 1"><freejoint/>{geoms.split('|')[1]}</body>
  </worldbody>
  {extra}
</mujoco>""")


@pytest.mark.parametrize("geoms, expected", [
    ('<geom size="0.1"/>|<geom size="0.1"/>', True),  # default bitmasks collide
    ('<geom size="0.1" contype="0" conaffinity="0"/>|<geom size="0.1" contype="0" conaffinity="0"/>', False),
    ('<geom size="0.1" contype="1" conaffinity="0"/>|<geom size="0.1" contype="0" conaffinity="1"/>', True),
    ('<geom size="0.1" contype="2" conaffinity="2"/>|<geom size="0.1" contype="1" conaffinity="1"/>', False),
    ('<geom size="0.1"/><geom size="0.1" pos="0.05 0 0"/>|<geom size="0.1" contype="0" conaffinity="0"/>', False),
])
def test_can_collide_follows_the_bitmask_filter(geoms, expected):
    """Two geoms of the same body never collide; bodies collide iff contype_i & conaffinity_j or the reverse."""
    assert can_collide(_xml(geoms)) is expected


def test_an_explicit_pair_can_collide_whatever_the_bitmasks():
    off = '<geom name="ga" size="0.1" contype="0" conaffinity="0"/>|<geom name="gb" size="0.1" contype="0" conaffinity="0"/>'
    assert can_collide(_xml(off, '<contact><pair geom1="ga" geom2="gb"/></contact>'))


def test_the_bitmask_check_agrees_with_mujocos_collision_pass():
    """Independent form: two overlapping spheres give MuJoCo contacts exactly when can_collide says so."""
    for geoms in ('<geom size="0.6"/>|<geom size="0.6"/>',
                  '<geom size="0.6" contype="2" conaffinity="2"/>|<geom size="0.6" contype="1" conaffinity="1"/>'):
        model = _xml(geoms)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        assert (data.ncon > 0) is can_collide(model)


@pytest.mark.parametrize("env", ["wall", "none"])
def test_the_plant_disables_contact_detection(env):
    plant = Plant(experiment(environment={"type": env}))
    assert plant.model.opt.disableflags & CONTACT
    assert plant.data.ncon == 0


@pytest.mark.parametrize("name", sorted(couplings.registered()))
def test_contact_detection_off_leaves_every_trace_bit_identical(name):
    """Each architecture's registry example, in contact with the wall: every signal equal to the last bit."""
    entry = couplings.registered()[name]
    # The wall at 0.5 m: every architecture's slave reaches it within 3 s (the reference does at 0.53 s).
    exp = experiment(**config.loading._merge(entry.example, {"architecture": {"type": name}, "sim": {"duration": 3.0},
                                                     "environment": {"position": 0.5}}))
    off = Simulation(exp)
    on = Simulation(exp)
    on.plant.model.opt.disableflags &= ~int(CONTACT)  # the model the loop steps (shared by reference)
    assert off.plant.model.opt.disableflags & CONTACT and not on.plant.model.opt.disableflags & CONTACT
    a, b = off.run(), on.run()
    assert a.metrics["contact_samples"] > 0
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
