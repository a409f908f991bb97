"""The shipped device models against independent closed forms, and the device loader's checks.

* Forward kinematics of every model at seeded random joint angles inside the limits, to 1e-9 m: the Panda
  against the product of its published modified-DH (Craig) transforms, the Phantom against the published
  closed form (Cavusoglu et al. 2002), the planar arms against plane trigonometry.
* Limits, damping, armature, masses read back from the compiled models against the published tables.
* Gravity compensation (``devices.compensate_gravity``) holds a released device at random poses within
  1e-6 rad over 1 s; without it the same devices fall (the test can fail).
* ``load_spec`` refuses what is not a device, naming the key and the file, and removes actuators/sensors.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj.core import devices
from teleop_mj.errors import ConfigError

PI = np.pi
NAMES = sorted(devices.SHIPPED)

#: Franka Emika Panda, modified DH (Craig): (a, d, alpha) per joint; the flange is d = 0.107 m.
PANDA_DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -PI / 2), (0.0, 0.316, PI / 2), (0.0825, 0.0, PI / 2),
            (-0.0825, 0.384, -PI / 2), (0.0, 0.0, PI / 2), (0.088, 0.0, PI / 2)]
PANDA_FLANGE = 0.107
PANDA_PROBE = 0.07  # the shipped probe: ee is 0.07 m beyond the flange along the flange's z
#: Franka's datasheet joint limits [rad].
PANDA_LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]
#: Gaz et al. 2019 (RA-L 4(4)) identified link masses [kg].
PANDA_MASSES = [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]
OMNI_L1 = OMNI_L2 = 0.13335
OMNI_SHOULDER = 0.16


def model_of(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(devices.DEVICES_DIR / f"{name}.xml"))


def random_poses(model: mujoco.MjModel, rng: np.random.Generator, n: int, margin: float = 0.05) -> np.ndarray:
    lo, hi = model.jnt_range[:, 0] + margin, model.jnt_range[:, 1] - margin
    return rng.uniform(lo, hi, size=(n, model.nq))


def site_pose(model, data, q, site):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return data.site(site).xpos.copy(), data.site(site).xmat.reshape(3, 3).copy()


# -- independent closed forms --------------------------------------------------------------------------

def mdh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's modified DH link transform Rx(alpha) Tx(a) Rz(theta) Tz(d), 4 x 4."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0.0, a],
                     [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca],
                     [0.0, 0.0, 0.0, 1.0]])


def panda_fk(q: np.ndarray, tool: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    for (a, d, alpha), theta in zip(PANDA_DH, q):
        T = T @ mdh(a, d, alpha, theta)
    return T @ mdh(0.0, PANDA_FLANGE + tool, 0.0, 0.0)


def omni_fk(theta1: float, theta2: float, theta3: float) -> np.ndarray:
    """The Phantom's published FK (Cavusoglu et al. 2002), its frame: y up, z towards the user, origin at the
    gimbal centre of the home pose; theta3 is the absolute elbow angle."""
    l1, l2 = OMNI_L1, OMNI_L2
    return np.array([-np.sin(theta1) * (l1 * np.cos(theta2) + l2 * np.sin(theta3)),
                     l2 - l2 * np.cos(theta3) + l1 * np.sin(theta2),
                     -l1 + np.cos(theta1) * (l1 * np.cos(theta2) + l2 * np.sin(theta3))])


def omni_in_world(p: np.ndarray) -> np.ndarray:
    """The published frame in the model's world (z up): (z_p + l1, x_p, y_p + h_s - l2)."""
    return np.array([p[2] + OMNI_L1, p[0], p[1] + OMNI_SHOULDER - OMNI_L2])


def planar_fk(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]),
                     l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1]), 0.0])


# -- kinematics ----------------------------------------------------------------------------------------

def test_panda_matches_the_product_of_its_modified_dh_transforms():
    model = model_of("panda7")
    data = mujoco.MjData(model)
    for q in random_poses(model, np.random.default_rng(7), 25):
        pos, rot = site_pose(model, data, q, "flange")
        T = panda_fk(q)
        np.testing.assert_allclose(pos, T[:3, 3], atol=1e-9, rtol=0)
        np.testing.assert_allclose(rot, T[:3, :3], atol=1e-9, rtol=0)
        ee, _ = site_pose(model, data, q, "ee")
        np.testing.assert_allclose(ee, panda_fk(q, PANDA_PROBE)[:3, 3], atol=1e-9, rtol=0)


def test_panda_home_is_qpos0_and_its_end_effector_is_above_the_table():
    model = model_of("panda7")
    home = np.array([0, -PI / 4, 0, -3 * PI / 4, 0, PI / 2, PI / 4])
    np.testing.assert_allclose(model.qpos0, home, atol=1e-15)
    np.testing.assert_allclose(model.key("home").qpos, home, atol=1e-15)
    data = mujoco.MjData(model)
    pos, rot = site_pose(model, data, home, "flange")
    assert 0.5 < pos[2] < 0.7 and 0.25 < pos[0] < 0.35 and abs(pos[1]) < 1e-12  # the exact check: DH test
    np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-12)  # flange pointing down at the table


def test_phantom_matches_its_published_forward_kinematics():
    model = model_of("phantom3")
    data = mujoco.MjData(model)
    for q in random_poses(model, np.random.default_rng(3), 25):
        pos, _ = site_pose(model, data, q, "ee")
        expected = omni_in_world(omni_fk(q[0], q[1], q[1] + q[2]))  # theta3 absolute = q2 + q3
        np.testing.assert_allclose(pos, expected, atol=1e-9, rtol=0)
    pos, _ = site_pose(model, data, np.zeros(3), "ee")  # the published origin is the home gimbal centre
    np.testing.assert_allclose(pos, omni_in_world(np.zeros(3)), atol=1e-12)


@pytest.mark.parametrize("name, l1, l2", [("planar2_master", 0.12, 0.12), ("planar2_slave", 0.40, 0.35)])
def test_planar_arms_match_plane_trigonometry(name, l1, l2):
    model = model_of(name)
    data = mujoco.MjData(model)
    for q in random_poses(model, np.random.default_rng(11), 25):
        pos, _ = site_pose(model, data, q, "ee")
        np.testing.assert_allclose(pos, planar_fk(q, l1, l2), atol=1e-9, rtol=0)


# -- parameters read back ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_every_device_is_a_bare_device_with_named_damped_limited_joints(name):
    model = model_of(name)
    assert model.nu == 0 and model.nsensor == 0  # the engine adds its own
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])
    assert {int(t) for t in model.jnt_type} == {int(mujoco.mjtJoint.mjJNT_HINGE)}  # a fixed base: no free joint
    assert all(model.joint(j).name for j in range(model.njnt))
    assert np.all(model.dof_damping > 0) and np.all(model.dof_armature > 0)
    assert np.all(model.jnt_limited == 1) and np.all(model.jnt_range[:, 0] < model.jnt_range[:, 1])
    assert np.all((model.qpos0 > model.jnt_range[:, 0]) & (model.qpos0 < model.jnt_range[:, 1]))
    home = model.key("home").qpos
    assert np.all((home > model.jnt_range[:, 0]) & (home < model.jnt_range[:, 1]))
    model.site("ee")
    colliding = [model.geom(g).name for g in range(model.ngeom)
                 if model.geom_contype[g] or model.geom_conaffinity[g]]
    assert colliding == []  # contacts come only from the environment's explicit pair
    tip = "ee_tip" if devices.SHIPPED[name] == "slave" else None
    if tip:  # a small sphere centred on ee
        g = model.geom(tip)
        assert g.type == mujoco.mjtGeom.mjGEOM_SPHERE and 0.005 <= g.size[0] <= 0.02
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.geom(tip).xpos, data.site("ee").xpos, atol=1e-15)
    else:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ee_tip") < 0


#: What docs/devices.md says of each model: joint ranges [rad], damping [N m s/rad], armature [kg m^2].
DOCUMENTED = {
    "planar2_master": ([(-1.5708, 1.5708), (-2.6, 2.6)], 0.002, 1e-4),
    "planar2_slave": ([(-2.5, 2.5), (-2.6, 2.6)], 0.5, 0.01),
    "phantom3": ([(-1.0, 1.0), (-0.5, 1.75), (-2.5, 1.5)], 0.001, 2e-4),
    "panda7": (PANDA_LIMITS, 1.0, 0.1),
}


@pytest.mark.parametrize("name", NAMES)
def test_limits_damping_and_armature_read_back_as_documented(name):
    ranges, damping, armature = DOCUMENTED[name]
    model = model_of(name)
    np.testing.assert_array_equal(model.jnt_range, ranges)
    np.testing.assert_array_equal(model.dof_damping, np.full(model.nv, damping))
    np.testing.assert_array_equal(model.dof_armature, np.full(model.nv, armature))


def test_panda_limits_and_masses_are_the_published_ones():
    model = model_of("panda7")
    np.testing.assert_array_equal(model.jnt_range, PANDA_LIMITS)
    links = [model.body(f"link{i}").id for i in range(1, 8)]
    np.testing.assert_array_equal(model.body_mass[links], PANDA_MASSES)
    np.testing.assert_allclose(model.body_ipos[model.body("link7").id], [0.010517, -0.004252, 0.061597])
    np.testing.assert_array_equal(model.dof_damping, np.full(7, 1.0))


@pytest.mark.parametrize("name, lo, hi", [("planar2_master", 0.1, 0.5), ("planar2_slave", 2.0, 5.0),
                                          ("phantom3", 0.1, 0.5), ("panda7", 15.0, 18.0)])
def test_each_device_moving_mass_is_sane(name, lo, hi):
    """Moving mass (bodies not welded to the world) in a realistic range: a desktop device a few hundred
    grams, the Panda its ~16 kg of links (Gaz et al.) plus the 0.1 kg probe."""
    _, device = devices.load_spec(name, tip="ee_tip" if devices.SHIPPED[name] == "slave" else None)
    assert lo < device.moving_mass < hi
    if name == "panda7":
        assert device.moving_mass == pytest.approx(sum(PANDA_MASSES) + 0.1, abs=1e-12)


# -- gravity compensation ------------------------------------------------------------------------------

def _release(name: str, *, compensated: bool, seed: int, poses: int = 4, seconds: float = 1.0) -> float:
    """The largest joint excursion [rad] over ``seconds`` of devices released at rest at random poses."""
    spec, _ = devices.load_spec(name)
    if compensated:
        devices.compensate_gravity(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    worst = 0.0
    for q in random_poses(model, np.random.default_rng(seed), poses, margin=0.3):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q
        for _ in range(int(round(seconds / model.opt.timestep))):
            mujoco.mj_step(model, data)
        worst = max(worst, float(np.max(np.abs(data.qpos - q))))
    return worst


@pytest.mark.parametrize("name", NAMES)
def test_gravity_compensation_holds_a_pose(name):
    assert _release(name, compensated=True, seed=5) < 1e-6


@pytest.mark.parametrize("name", ["phantom3", "panda7"])
def test_without_compensation_the_vertical_arms_fall(name):
    assert _release(name, compensated=False, seed=5, poses=1, seconds=0.2) > 1e-3


# -- the loader's checks -------------------------------------------------------------------------------

def _xml(tmp_path: Path, body: str, extra: str = "") -> Path:
    f = tmp_path / "dev.xml"
    f.write_text(f"<mujoco><worldbody>{body}</worldbody>{extra}</mujoco>")
    return f


ARM = '<body name="l"><joint name="j" type="hinge"/><geom size="0.1"/><site name="ee"/></body>'


def test_load_spec_accepts_a_device_and_removes_its_actuators_and_sensors(tmp_path):
    f = _xml(tmp_path, ARM, '<actuator><motor name="m" joint="j"/></actuator>'
                            '<sensor><jointpos name="p" joint="j"/></sensor>')
    spec, device = devices.load_spec(f, key="master.model")
    model = spec.compile()
    assert model.nu == 0 and model.nsensor == 0
    assert device.removed == ("actuator m", "sensor p") and device.joints == ("j",) and device.home == (0.0,)
    _, panda = devices.load_spec("panda7", tip="ee_tip")
    np.testing.assert_array_equal(panda.home, model_of("panda7").key("home").qpos)
    assert panda.joints == tuple(f"joint{i}" for i in range(1, 8))


@pytest.mark.parametrize("body, extra, message", [
    ('<body><freejoint name="f"/><geom size="0.1"/><site name="ee"/></body>', "", "free or ball joint"),
    ('<body><joint type="hinge"/><geom size="0.1"/><site name="ee"/></body>', "", "unnamed joint"),
    ('<body name="l"><joint name="j" type="hinge"/><geom size="0.1"/></body>', "", "no site 'ee'"),
    ('<geom size="0.1"/><site name="ee"/>', "", "no joints"),
    ('<body name="l"><joint name="j" type="hinge" limited="true" range="1 0"/><geom size="0.1"/>'
     '<site name="ee"/></body>', "", "MuJoCo cannot"),
])
def test_load_spec_refuses_what_is_not_a_device(tmp_path, body, extra, message):
    f = _xml(tmp_path, body, extra)
    with pytest.raises(ConfigError, match=rf"^slave\.model: .*{message}") as info:
        devices.load_spec(f, key="slave.model")
    assert "\n" not in str(info.value)


def test_a_slave_needs_its_tip_and_a_path_must_exist(tmp_path):
    f = _xml(tmp_path, ARM)
    with pytest.raises(ConfigError, match=r"^slave\.model: dev\.xml has no geom 'ee_tip'"):
        devices.load_spec(f, tip="ee_tip", key="slave.model")
    with pytest.raises(ConfigError, match=r"^slave\.model: no such MJCF file or shipped device \(got 'panda8'"):
        devices.load_spec("panda8", key="slave.model")
    assert devices.device_path("panda7") == devices.DEVICES_DIR / "panda7.xml"
