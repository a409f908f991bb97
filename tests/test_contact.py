"""The environment as geometric contact, at the plant: plain Python loops of ``mj_step`` with a shipped
slave, gravity compensated, and a plane or box from :mod:`teleop_mj.core.contact` (no coupling, no delay).

* The acceptance test of issue 16: a constant task-space push of F newtons along -normal against planes of
  seeded random orientation gives a steady contact force F along the normal within 2 % and a penetration
  F / Ke within 3 % (measured: ~1e-4); the same for a face of a rotated box.
* The force law at every sample of a transient: f_n = max(0, Ke p + Be dp/dt), with p and dp/dt from the
  site's position and velocity (closed-form geometry, not MuJoCo's collision); Ke and Be recovered from
  the trace by least squares; zero (not pulling) while separating.
* The weight in solref is MuJoCo's own diagonal (``efc_diagA``) in every configuration, although the true
  constraint inertia changes with it.
* The sensor: world frame, the force the slave applies to the environment (f_e . n < 0 when pushing),
  equal to minus MuJoCo's contact force on the tip.
* Friction: a tangential push below mu f_n holds the contact point; above it, it slides.
* Config: plane and box keys validated; refused for the 1-DoF scene; the wall untouched.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.config.schema import EnvironmentConfig
from teleop_mj.core import contact, devices
from teleop_mj.errors import ConfigError

F = 10.0  # push [N]
KE, BE = 2000.0, 50.0


def random_unit(rng: np.random.Generator) -> np.ndarray:
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


class Scene:
    """A gravity-compensated slave at its home pose with an environment touching its tip (zero gap)."""

    def __init__(self, name: str, env: EnvironmentConfig):
        spec, _ = devices.load_spec(name, tip="ee_tip")
        devices.compensate_gravity(spec)
        contact.add_environment(spec, env)
        self.model = spec.compile()
        contact.set_contact(self.model, env)
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = self.model.key("home").qpos
        self.env = env
        self.radius = float(self.model.geom("ee_tip").size[0])
        self.site = self.model.site("ee").id
        self.tip_body = int(self.model.geom("ee_tip").bodyid[0])
        self.sensor = contact.force_sensor(self.model)
        self.jac = np.zeros((3, self.model.nv))
        mujoco.mj_forward(self.model, self.data)

    @staticmethod
    def home_tip(name: str) -> tuple[np.ndarray, float]:
        model = mujoco.MjModel.from_xml_path(str(devices.DEVICES_DIR / f"{name}.xml"))
        data = mujoco.MjData(model)
        data.qpos[:] = model.key("home").qpos
        mujoco.mj_kinematics(model, data)
        return data.site("ee").xpos.copy(), float(model.geom("ee_tip").size[0])

    @property
    def f_e(self) -> np.ndarray:
        return self.data.sensordata[self.sensor.adr:self.sensor.adr + 3].copy()

    @property
    def ee(self) -> np.ndarray:
        return self.data.site_xpos[self.site].copy()

    def ee_velocity(self) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self.jac, None, self.site)
        return self.jac @ self.data.qvel

    def step(self, force: np.ndarray, *, at_contact: bool = False) -> None:
        """Apply ``force`` [N] (world frame) at the tip centre (or at the contact point), step, and bring
        every derived quantity (sensors, contacts) to the new state."""
        if at_contact and self.data.ncon:
            mujoco.mj_jac(self.model, self.data, self.jac, None, self.data.contact[0].pos.copy(), self.tip_body)
        else:
            mujoco.mj_jacSite(self.model, self.data, self.jac, None, self.site)
        self.data.qfrc_applied[:] = self.jac.T @ force
        mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)


def plane_at_tip(name: str, normal: np.ndarray, **kw) -> EnvironmentConfig:
    ee, r = Scene.home_tip(name)
    return EnvironmentConfig(type="plane", position=list(ee - r * normal), normal=list(normal),
                             stiffness=kw.pop("stiffness", KE), damping=kw.pop("damping", BE), **kw)


def press(scene: Scene, normal: np.ndarray, seconds: float = 2.0) -> tuple[float, float, np.ndarray]:
    """Push F along -normal for ``seconds``: the contact force along the normal and the penetration
    (closed form, from the site), averaged over the last 0.1 s, and the last f_e."""
    steps = int(round(seconds / scene.model.opt.timestep))
    tail = int(round(0.1 / scene.model.opt.timestep))
    fn, pen = [], []
    for k in range(steps):
        scene.step(-F * normal)
        if k >= steps - tail:
            fn.append(-scene.f_e @ normal)
            pen.append(contact.penetration(scene.env, scene.ee, scene.radius))
    return float(np.mean(fn)), float(np.mean(pen)), scene.f_e


# -- the acceptance test of issue 16 -------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_a_constant_push_against_a_plane_of_any_orientation_gives_F_and_F_over_Ke(seed):
    normal = random_unit(np.random.default_rng(100 + seed))
    scene = Scene("panda7", plane_at_tip("panda7", normal))
    fn, pen, f_e = press(scene, normal)
    assert fn == pytest.approx(F, rel=0.02)
    assert pen == pytest.approx(F / KE, rel=0.03)
    # What is met: both to about 1e-4, and the force is along the normal only (frictionless).
    assert fn == pytest.approx(F, rel=1e-3) and pen == pytest.approx(F / KE, rel=1e-3)
    np.testing.assert_allclose(f_e, (f_e @ normal) * normal, atol=1e-6 * F)  # along the normal only
    depth = contact.penetration(scene.env, scene.ee, scene.radius)  # the closed form, now
    assert scene.data.contact[0].dist == pytest.approx(-depth, abs=1e-12)  # = MuJoCo's collision depth


@pytest.mark.parametrize("integrator, solver", [("EULER", "NEWTON"), ("IMPLICIT", "NEWTON"), ("RK4", "NEWTON"),
                                                ("IMPLICITFAST", "CG"), ("IMPLICITFAST", "PGS")])
def test_the_push_holds_for_every_integrator_and_solver(integrator, solver):
    normal = random_unit(np.random.default_rng(100))
    scene = Scene("panda7", plane_at_tip("panda7", normal))
    scene.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    scene.model.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver}")
    fn, pen, _ = press(scene, normal)
    assert fn == pytest.approx(F, rel=1e-3) and pen == pytest.approx(F / KE, rel=1e-3)


@pytest.mark.parametrize("angle", [0.3, 2.5])
def test_the_planar_slave_presses_a_plane_of_normal_in_its_plane(angle):
    normal = np.array([np.cos(angle), np.sin(angle), 0.0])
    scene = Scene("planar2_slave", plane_at_tip("planar2_slave", normal))
    fn, pen, _ = press(scene, normal)
    assert fn == pytest.approx(F, rel=1e-3) and pen == pytest.approx(F / KE, rel=1e-3)


@pytest.mark.parametrize("face", [0, 2, 4])
def test_the_touched_face_of_a_rotated_box_gives_the_same(face):
    rng = np.random.default_rng(7 + face)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    size = np.array([0.08, 0.05, 0.12])
    axis, sign = face // 2, 1.0 if face % 2 == 0 else -1.0
    normal = sign * rot.reshape(3, 3)[:, axis]  # outward normal of that face
    ee, r = Scene.home_tip("panda7")
    env = EnvironmentConfig(type="box", position=list(ee - (r + size[axis]) * normal), size=list(size),
                            quat=list(quat), stiffness=KE, damping=BE)
    scene = Scene("panda7", env)
    fn, pen, f_e = press(scene, normal)
    assert fn == pytest.approx(F, rel=1e-3) and pen == pytest.approx(F / KE, rel=1e-3)
    np.testing.assert_allclose(f_e, (f_e @ normal) * normal, atol=1e-6 * F)  # along the normal only


def test_plane_quat_turns_z_onto_the_normal():
    rng = np.random.default_rng(5)
    for n in [random_unit(rng) for _ in range(20)] + [np.array([0, 0, 1.0]), np.array([0, 0, -1.0])]:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, contact.plane_quat(n))
        np.testing.assert_allclose(rot.reshape(3, 3)[:, 2], n, atol=1e-12)


@pytest.mark.parametrize("kind", ["plane", "box"])
def test_the_closed_form_penetration_is_mujocos_collision_depth(kind):
    """Sphere centres scattered around a tilted plane / a rotated box (faces, edges, corners, inside):
    ``contact.penetration`` equals MuJoCo's -dist wherever MuJoCo reports the contact."""
    rng = np.random.default_rng(17)
    radius = 0.01
    spec = mujoco.MjSpec.from_string(
        f'<mujoco><worldbody><body name="probe" mocap="true"><geom name="ee_tip" type="sphere" size="{radius}"'
        ' contype="0" conaffinity="0"/></body></worldbody></mujoco>')
    if kind == "plane":
        env = EnvironmentConfig(type="plane", position=[0.1, -0.2, 0.3], normal=list(random_unit(rng)))
    else:
        env = EnvironmentConfig(type="box", position=[0.1, -0.2, 0.3], size=[0.05, 0.02, 0.08],
                                quat=list(rng.normal(size=4)))
    contact.add_environment(spec, env)
    model = spec.compile()
    data = mujoco.MjData(model)
    seen = 0
    for _ in range(400):
        centre = np.asarray(env.position) + rng.uniform(-0.1, 0.1, 3)
        data.mocap_pos[0] = centre
        mujoco.mj_forward(model, data)
        depth = contact.penetration(env, centre, radius)
        if data.ncon:
            seen += 1
            assert -data.contact[0].dist == pytest.approx(depth, abs=1e-9)
        else:
            assert depth <= 1e-9
    assert seen > 50


# -- the force law, sample by sample --------------------------------------------------------------------

def test_the_normal_force_is_ke_p_plus_be_dp_at_every_sample_and_never_pulls():
    """Approach at 0.3 m/s, hit, bounce off (no push): every sample in contact obeys
    f_n = max(0, Ke p + Be dp/dt) with p and dp/dt from the site (dp/dt = -n . v_ee: a sphere's contact
    point moves along n with its centre); Ke, Be come back from a least-squares fit of the trace."""
    normal = random_unit(np.random.default_rng(3))
    env = plane_at_tip("panda7", normal, damping=60.0)
    scene = Scene("panda7", env)
    mujoco.mj_jacSite(scene.model, scene.data, scene.jac, None, scene.site)
    scene.data.qvel[:] = np.linalg.pinv(scene.jac) @ (-0.3 * normal)  # the tip approaches the plane
    mujoco.mj_forward(scene.model, scene.data)
    rows, pulled = [], 0
    for _ in range(400):
        scene.step(np.zeros(3))
        p = contact.penetration(env, scene.ee, scene.radius)
        dp = -normal @ scene.ee_velocity()
        fn = -scene.f_e @ normal
        if p > 0:
            law = env.stiffness * p + env.damping * dp
            # O(i) terms (i = 1e-4, times the true-to-approximate inertia ratio): within 0.1 %.
            assert fn == pytest.approx(max(0.0, law), abs=1e-3 * max(1.0, abs(law)))
            if law > 1e-3:
                rows.append((p, dp, fn))
            elif law < -1e-3:
                pulled += 1
        else:
            assert fn == 0.0
    assert pulled > 0 and len(rows) > 20  # both regimes seen: pushing, and separating faster than Ke p / Be
    a = np.array(rows)
    (ke, be), *_ = np.linalg.lstsq(a[:, :2], a[:, 2], rcond=None)
    assert ke == pytest.approx(env.stiffness, rel=1e-3) and be == pytest.approx(env.damping, rel=1e-3)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_damping_part_is_be_times_the_normal_velocity(seed):
    """A press at constant normal velocity: the tip held 2 mm deep and moving at v_n (set directly as the
    state), for speeds into and out of the plane; the force minus Ke p is Be v_n (clamped at -Ke p)."""
    rng = np.random.default_rng(60 + seed)
    normal = random_unit(rng)
    env = plane_at_tip("panda7", normal, damping=80.0)
    env = env.model_copy(update={"position": tuple(np.asarray(env.position) + 2e-3 * normal)})  # 2 mm deep
    scene = Scene("panda7", env)
    m, d = scene.model, scene.data
    mujoco.mj_jacSite(m, d, scene.jac, None, scene.site)
    lift = np.linalg.pinv(scene.jac)
    for v_n in (0.3, 0.1, 0.01, 0.0, -0.01, -0.02, -0.1):  # dp/dt: > 0 pressing in
        d.qvel[:] = lift @ (-v_n * normal)
        mujoco.mj_forward(m, d)
        p = contact.penetration(env, scene.ee, scene.radius)
        assert p == pytest.approx(2e-3, abs=1e-12)
        damping_part = -scene.f_e @ normal - env.stiffness * p
        assert damping_part == pytest.approx(max(env.damping * v_n, -env.stiffness * p), abs=1e-3 * F)


def test_worlds_of_one_model_each_have_their_own_pair():
    """Two slaves at the same place in one model (the worlds' layout: attached specs under prefixes),
    each with its own plane and stiffness: each touches only its own, with its own law."""
    normal = np.array([0.0, 0.0, 1.0])
    envs = [plane_at_tip("panda7", normal, stiffness=k) for k in (1000.0, 3000.0)]
    parent = None
    for i, env in enumerate(envs):
        child, _ = devices.load_spec("panda7", tip="ee_tip")
        devices.compensate_gravity(child)
        contact.add_environment(child, env)
        if parent is None:
            parent = mujoco.MjSpec()
            for option in ("timestep", "integrator", "gravity", "cone", "impratio", "enableflags"):
                setattr(parent.option, option, getattr(child.option, option))  # no attach conflict
        parent.attach(child, prefix=f"w{i}/", frame=parent.worldbody.add_frame())
    model = parent.compile()
    for i, env in enumerate(envs):
        contact.set_contact(model, env, pair=f"w{i}/environment")
        assert contact.contact_weight(model, f"w{i}/environment") == pytest.approx(
            contact.contact_weight(Scene("panda7", env).model), rel=1e-12)
    data = mujoco.MjData(model)
    data.qpos[:] = np.tile(mujoco.MjModel.from_xml_path(str(devices.DEVICES_DIR / "panda7.xml")).qpos0, 2)
    jac = np.zeros((3, model.nv))
    for _ in range(2000):
        mujoco.mj_forward(model, data)
        data.qfrc_applied[:] = 0.0
        for i in range(2):
            mujoco.mj_jacSite(model, data, jac, None, model.site(f"w{i}/ee").id)
            data.qfrc_applied[:] += jac.T @ (-F * normal)
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    assert data.ncon == 2  # no contact across worlds
    for i, env in enumerate(envs):
        f_e = data.sensordata[contact.force_sensor(model, f"w{i}/f_e").adr:][:3]
        p = contact.penetration(env, data.site(f"w{i}/ee").xpos, 0.01)
        assert -f_e @ normal == pytest.approx(F, rel=1e-3) and p == pytest.approx(F / env.stiffness, rel=1e-3)


def test_solref_uses_mujocos_own_diagonal_in_every_configuration():
    """``efc_diagA`` of the contact's normal row is contact_weight (body_invweight0 of the tip's body) at
    random poses, while the true J M^-1 J^T along the normal changes with the pose: the law must not use
    it."""
    normal = np.array([0.0, 0.0, 1.0])
    scene = Scene("panda7", plane_at_tip("panda7", normal))
    m, d = scene.model, scene.data
    w = contact.contact_weight(m)
    assert w == m.body_invweight0[scene.tip_body, 0]
    rng = np.random.default_rng(9)
    true = []
    for _ in range(5):
        d.qpos[:] = m.key("home").qpos + rng.uniform(-0.2, 0.2, m.nq)
        mujoco.mj_kinematics(m, d)
        # Move the plane under the tip, 1 mm deep, so that the contact exists at this pose.
        m.geom_pos[m.geom("environment").id] = d.site("ee").xpos - (scene.radius - 1e-3) * normal
        mujoco.mj_forward(m, d)
        assert d.ncon == 1 and d.efc_diagA[0] == w
        jac = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jac, None, d.contact[0].pos.copy(), scene.tip_body)
        minv_jt = np.zeros((3, m.nv))
        mujoco.mj_solveM(m, d, minv_jt, jac)  # rows: M^-1 J^T, transposed
        true.append(normal @ jac @ minv_jt.T @ normal)
    assert np.ptp(true) > 0.05 * w  # the configuration-dependent inertia, which the law does not see


def test_the_sensor_is_the_force_on_the_environment_in_the_world_frame():
    normal = random_unit(np.random.default_rng(21))
    scene = Scene("panda7", plane_at_tip("panda7", normal))
    press(scene, normal, seconds=1.0)
    m, d = scene.model, scene.data
    assert d.ncon == 1 and scene.sensor == contact.ForceSensor(adr=0, dim=3, frame="world")
    local = np.zeros(6)
    mujoco.mj_contactForce(m, d, 0, local)
    frame = d.contact[0].frame.reshape(3, 3)  # rows: normal, tangents; force of geom[0] on geom[1]
    on_tip = frame.T @ local[:3] * (1.0 if d.contact[0].geom[1] == m.geom("ee_tip").id else -1.0)
    np.testing.assert_allclose(scene.f_e, -on_tip, atol=1e-9)
    assert scene.f_e @ normal < -0.9 * F  # pushing into the environment: f_e points into it


def test_no_contact_reads_zero():
    normal = np.array([0.0, 0.0, 1.0])
    ee, r = Scene.home_tip("panda7")
    env = EnvironmentConfig(type="plane", position=list(ee - (r + 0.01) * normal), normal=list(normal),
                            stiffness=KE, damping=BE)
    scene = Scene("panda7", env)
    for _ in range(10):
        scene.step(np.zeros(3))
    assert scene.data.ncon == 0 and np.all(scene.f_e == 0.0)


# -- friction -------------------------------------------------------------------------------------------

def _slip(normal: np.ndarray, tangent: np.ndarray, fraction: float, mu: float = 0.5) -> tuple[float, float]:
    """Press F, then add a tangential push ``fraction * mu * F`` at the contact point (no moment about the
    tip): the slip speed of the tip's material point at the contact over the last second [m/s], and
    f_e's tangential component."""
    scene = Scene("panda7", plane_at_tip("panda7", normal, friction=mu))
    dt = scene.model.opt.timestep
    for _ in range(1000):
        scene.step(-F * normal)
    slip = 0.0
    for k in range(3000):
        scene.step(-F * normal + fraction * mu * F * tangent, at_contact=True)
        if k >= 2000:
            mujoco.mj_jac(scene.model, scene.data, scene.jac, None, scene.data.contact[0].pos.copy(),
                          scene.tip_body)
            slip += (scene.jac @ scene.data.qvel) @ tangent * dt
    return slip / 1.0, float(scene.f_e @ tangent)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_tangential_push_below_mu_f_holds_and_above_it_slides(seed):
    rng = np.random.default_rng(40 + seed)
    normal = random_unit(rng)
    tangent = np.cross(normal, random_unit(rng))
    tangent /= np.linalg.norm(tangent)
    hold, f_t = _slip(normal, tangent, 0.8)
    assert abs(hold) < 1e-6 and f_t == pytest.approx(0.8 * 0.5 * F, rel=1e-3)
    slide, _ = _slip(normal, tangent, 1.2)
    assert slide > 1e-3


# -- config ---------------------------------------------------------------------------------------------

def test_geometric_environments_are_refused_for_the_one_dof_scene():
    for env in ({"type": "plane", "position": [0, 0, 0], "normal": [0, 0, 1]},
                {"type": "box", "position": [0, 0, 0], "size": [0.1, 0.1, 0.1]}):
        with pytest.raises(ConfigError, match=rf"^environment\.type: {env['type']} needs an articulated slave"):
            config.load_dict({"architecture": "pp", "environment": env})


def test_the_normal_is_normalised_and_bad_vectors_are_named():
    env = EnvironmentConfig(type="plane", position=[0, 0, 0], normal=[0, 3, 4])
    assert env.normal == (0.0, 0.6, 0.8)
    for bad, key in (({"normal": [0, 0, 0]}, "normal"), ({"normal": [0, 1]}, "normal"),
                     ({"position": 0.8}, "position"), ({"normal": [0, 0, 1], "size": [1, 1, 1]}, "size"),
                     ({"normal": [0, 0, 1], "friction": -0.1}, "friction")):
        data = {"type": "plane", "position": [0, 0, 0], "normal": [0, 0, 1], **bad}
        with pytest.raises(ConfigError, match=rf"^environment\.{key}: "):
            config.load_dict({"architecture": "pp", "environment": data})


def test_the_wall_config_is_untouched():
    """The 1-DoF types keep their scalar position and their resolved keys (no geometric key appears)."""
    exp = config.load_dict({"architecture": "pp"})
    assert exp.model_dump(mode="json")["environment"] == {"type": "wall", "position": 0.8, "stiffness": 200.0,
                                                          "damping": 10.0, "profile": None}
    with pytest.raises(ConfigError, match=r"^environment\.position: Input should be a valid number$"):
        config.load_dict({"architecture": "pp", "environment": {"position": [0, 0, 1]}})
    with pytest.raises(ValueError, match="not geometry"):
        contact.add_environment(mujoco.MjSpec(), exp.environment)
