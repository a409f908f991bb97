"""Regenerate the README's multi-DoF pictures (issue 16, item 8) into docs/img/.

    MUJOCO_GL=egl PYTHONPATH=. python scripts/mdof_pictures.py [--out docs/img] [--work /tmp/mdof_pictures]

1. Runs the shipped phantom3 master driving the panda7 slave (``configs``-free: the config is written
   here, a PP coupling over a 20-sample delay each way, the operator's PID pulling the stylus around a
   circle in the x-z plane), through ``teleop-mj run``'s own path (``run_experiment``).
2. ``mdof_scene.png``: a 3D view of both devices at the run's last sample, rendered headless with
   MuJoCo's offscreen renderer (EGL; ``MUJOCO_GL`` defaults to ``egl`` here), the master beside the slave
   where the recording's scene puts it (``output.articulated.run_parts``'s offset), the end-effector
   paths of the whole run as dots, and ``f_h`` / ``f_e`` as arrows (5 mm per N, as in the recording).
   The poses are MuJoCo's own: the run's ``q_m``, ``q_s`` written into the combined model's ``qpos``.
3. ``mdof_trace_x.png``, ``_y``, ``_z``: ``teleop-mj plot``'s figure of each task axis.

Every PNG is checked to be under 200 kB.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless OpenGL

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 200_000
#: The run: PP over 20 samples each way at 1 kHz, a 3 cm circle in x-z at 0.5 Hz, 4 s.
CONFIG = dict(
    name="mdof_phantom3_panda7",
    description="phantom3 master driving the panda7 slave, PP, 20 ms delay each way, free motion",
    architecture={"type": "pp"}, sim={"duration": 4.0}, channel={"delay": 20}, environment={"type": "none"},
    master={"model": "devices/phantom3.xml", "end_effector": "ee"},
    slave={"model": "devices/panda7.xml", "end_effector": "ee"},
    operator={"type": "pid", "kp": 200.0, "ki": 0.0, "kd": 4.0, "reference": [
        {"type": "sine", "amplitude": 0.03, "frequency": 0.5, "phase": 0.0},
        {"type": "constant", "value": 0.0},
        {"type": "sine", "amplitude": 0.03, "frequency": 0.5, "phase": -1.5707963267948966, "offset": 0.03}]},
)
FORCE_SCALE = 0.005  # [m/N], output.articulated.FORCE_SCALE


def run(work: Path) -> Path:
    from teleop_mj.cli.commands.run import run_experiment

    work.mkdir(parents=True, exist_ok=True)
    cfg = work / "mdof_phantom3_panda7.yaml"
    cfg.write_text(yaml.safe_dump(CONFIG, sort_keys=False))
    _, out, _ = run_experiment(cfg, out=work / "run", rrd=False)
    return out


def _add_marker(scene: mujoco.MjvScene, kind: int, size, pos, rgba, *, frm=None, to=None) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
    if frm is not None:
        mujoco.mjv_connector(g, kind, float(size[0]), np.asarray(frm, float), np.asarray(to, float))
    scene.ngeom += 1


def scene_picture(run_dir: Path, path: Path, *, width: int = 800, height: int = 500, azimuth: float = 120.0,
                  elevation: float = -20.0, distance: float = 1.7) -> None:
    from teleop_mj import config
    from teleop_mj.core import task_space
    from teleop_mj.output import articulated

    exp = config.load(run_dir / "config.yaml")
    trace = np.load(run_dir / "trace.npz")
    offset = np.asarray(articulated.run_parts(task_space.build_model(exp), exp)[0].offset)
    spec = task_space.build_spec(exp)
    for body in spec.worldbody.bodies:  # the master beside the slave, as the recording draws it
        if body.name.startswith("master/"):
            body.pos = np.asarray(body.pos) + offset
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.2, 1.2, 0.01], pos=[0.2, offset[1] / 2, 0],
                            rgba=[0.85, 0.85, 0.82, 1], contype=0, conaffinity=0)
    spec.worldbody.add_light(pos=[0.5, offset[1] / 2, 2.0], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    model = spec.compile()
    data = mujoco.MjData(model)
    joints = {side: [model.jnt_qposadr[j] for j in range(model.njnt) if model.joint(j).name.startswith(side + "/")]
              for side in ("master", "slave")}
    k = len(trace["t"]) - 1
    sites = {"master": model.site("master/ee").id, "slave": model.site("slave/ee").id}
    paths = {side: [] for side in sites}
    for i in range(0, k + 1, 40):  # the end effectors' paths, every 40 ms
        data.qpos[joints["master"]] = trace["q_m"][i]
        data.qpos[joints["slave"]] = trace["q_s"][i]
        mujoco.mj_kinematics(model, data)
        for side, s in sites.items():
            paths[side].append(data.site_xpos[s].copy())
    data.qpos[joints["master"]] = trace["q_m"][k]
    data.qpos[joints["slave"]] = trace["q_s"][k]
    mujoco.mj_forward(model, data)
    model.vis.global_.offwidth, model.vis.global_.offheight = max(width, 640), max(height, 480)
    cam = mujoco.MjvCamera()
    # from the front (+x) and the master's side, a little above: the slave's arm in profile, the master left
    cam.lookat[:] = [0.1, offset[1] / 2, 0.3]
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    model.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
    model.vis.rgba.haze[:] = (1.0, 1.0, 1.0, 1.0)
    with mujoco.Renderer(model, height, width) as r:
        r.update_scene(data, camera=cam)
        colours = {"master": (0.12, 0.47, 0.71, 1.0), "slave": (1.0, 0.5, 0.05, 1.0)}
        for side, pts in paths.items():
            for p in pts:
                _add_marker(r.scene, mujoco.mjtGeom.mjGEOM_SPHERE, (0.004, 0, 0), p, colours[side])
        for side, force in (("master", "f_h"), ("slave", "f_e")):
            f = np.zeros(3)
            task = getattr(exp, side).task
            f[[config.task.AXES[a] for a in task]] = trace[force][k]
            tip = data.site_xpos[sites[side]]
            if np.linalg.norm(f) * FORCE_SCALE > 1e-3:
                _add_marker(r.scene, mujoco.mjtGeom.mjGEOM_ARROW, (0.006, 0, 0), tip, colours[side],
                            frm=tip, to=tip + f * FORCE_SCALE)
        img = r.render()
    _save_png(img, path)


def _save_png(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    im = Image.fromarray(img)
    im.save(path, optimize=True)
    if path.stat().st_size > MAX_BYTES:  # a palette of 256 colours keeps a render well under the limit
        im.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    p.add_argument("--work", type=Path, default=Path("/tmp/mdof_pictures"))
    args = p.parse_args(argv)
    from teleop_mj.output import plotting

    run_dir = run(args.work)
    args.out.mkdir(parents=True, exist_ok=True)
    written = [args.out / "mdof_scene.png"]
    scene_picture(run_dir, written[0])
    figures = plotting.plot_run(run_dir, args.work / "png")
    for f in figures:
        if f.name.startswith("figure_"):
            target = args.out / f"mdof_trace_{f.stem[len('figure_'):]}.png"
            shutil.copyfile(f, target)
            written.append(target)
    for w in written:
        size = w.stat().st_size
        print(f"wrote {w} ({size / 1000:.0f} kB)")
        if size > MAX_BYTES:
            print(f"{w}: {size} B is over {MAX_BYTES} B", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
