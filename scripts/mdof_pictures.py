"""Regenerate the README's multi-DoF pictures (issue 16, item 8) into docs/img/.

    MUJOCO_GL=egl PYTHONPATH=. python scripts/mdof_pictures.py [--out docs/img] [--work /tmp/mdof_pictures]

1. Runs ``configs/mdof_pp_plane_delay10.yaml`` (the phantom3 master driving the panda7 slave onto the plane,
   PP over 10 samples of delay each way: approach, press 1 cm beyond the surface, slide) through
   ``teleop-mj run``'s own path (``run_experiment``), and the same path with each family of
   :data:`FAMILIES` (their ``configs/mdof_<arch>_plane_delay10.yaml``).
2. ``mdof_scene.png``: a 3D view of both devices at :data:`INSTANT` (in contact, mid-slide), rendered
   headless with MuJoCo's offscreen renderer (EGL; ``MUJOCO_GL`` defaults to ``egl`` here): the plane as
   the run's model has it, the master beside the slave where the recording's scene puts it
   (``output.articulated.run_parts``'s offset), the end-effector paths of the whole run as dots, and
   ``f_h`` / ``f_e`` as arrows (2 cm per N: :data:`FORCE_SCALE`). The poses are MuJoCo's own: the run's
   ``q_m``, ``q_s`` written into the combined model's ``qpos``.
3. ``mdof_families.png``: the slave's tip on the plane at the same instant, one close-up per family, with
   its ``f_e`` arrow and the tip's path.
4. ``mdof_trace_x.png``, ``_y``, ``_z``: ``teleop-mj plot``'s figure of each task axis of the PP run
   (f_h against f_e in its force panel).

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

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 200_000
#: One architecture per family, each at the same instant, for mdof_families.png.
FAMILIES = ("pp", "four_channel", "scattering_pp", "two_layer_pp", "tdpa_pp")
#: The pictured instant [s]: pressed into the plane, halfway along the slide (1.5-3.0 s).
INSTANT = 2.25
#: Arrow length per newton [m/N]: 4x the recording's (output.articulated.FORCE_SCALE, 5 mm/N), so that a
#: 1 N contact force is visible at this size; the close-ups 8x.
FORCE_SCALE = 0.02
CLOSE_FORCE_SCALE = 0.04


def run(work: Path, arch: str = "pp") -> Path:
    from teleop_mj.cli.commands.run import run_experiment

    work.mkdir(parents=True, exist_ok=True)
    cfg = ROOT / "configs" / f"mdof_{arch}_plane_delay10.yaml"
    _, out, _ = run_experiment(cfg, out=work / f"run_{arch}", rrd=False)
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


COLOURS = {"master": (0.12, 0.47, 0.71, 1.0), "slave": (1.0, 0.5, 0.05, 1.0)}


def render(run_dir: Path, *, t: float, width: int, height: int, lookat, azimuth: float, elevation: float,
           distance: float, sides=("master", "slave"), scale: float = FORCE_SCALE) -> tuple[np.ndarray, dict]:
    """The run's devices at time ``t`` [s] seen from the given free camera, with the end effectors' paths
    (``sides``) as dots and f_h / f_e as arrows; returns the (height, width, 3) image and what was drawn
    (``k``, the tip positions, the forces in world axes [N])."""
    from teleop_mj import config
    from teleop_mj.core import task_space
    from teleop_mj.output import articulated

    exp = config.load(run_dir / "config.yaml")
    trace = np.load(run_dir / "trace.npz")
    offset = np.asarray(articulated.run_parts(task_space.build_model(exp), exp)[0].offset)
    spec = task_space.build_spec(exp)  # the environment's plane included, drawn as the run's model has it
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
    k = min(int(round(t / exp.sim.dt)), len(trace["t"]) - 1)
    sites = {"master": model.site("master/ee").id, "slave": model.site("slave/ee").id}
    paths = {side: [] for side in sites}
    for i in range(0, len(trace["t"]), 40):  # the end effectors' paths over the whole run, every 40 samples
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
    cam.lookat[:] = lookat if lookat is not None else [0.1, offset[1] / 2, 0.3]
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    model.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
    model.vis.rgba.haze[:] = (1.0, 1.0, 1.0, 1.0)
    drawn = {"k": k, "tip": {}, "force": {}}
    with mujoco.Renderer(model, height, width) as r:
        r.update_scene(data, camera=cam)
        for side in sides:
            for p in paths[side]:
                _add_marker(r.scene, mujoco.mjtGeom.mjGEOM_SPHERE, (0.004, 0, 0), p, COLOURS[side])
        for side, force in (("master", "f_h"), ("slave", "f_e")):
            f = np.zeros(3)
            task = getattr(exp, side).task
            f[[config.task.AXES[a] for a in task]] = trace[force][k]
            tip = data.site_xpos[sites[side]].copy()
            drawn["tip"][side], drawn["force"][force] = tip, f
            if side in sides and np.linalg.norm(f) * scale > 1e-3:
                _add_marker(r.scene, mujoco.mjtGeom.mjGEOM_ARROW, (0.006, 0, 0), tip, COLOURS[side],
                            frm=tip, to=tip + f * scale)
        img = r.render()
    return img, drawn


def scene_picture(run_dir: Path, path: Path, *, width: int = 800, height: int = 500) -> dict:
    """mdof_scene.png: both devices at :data:`INSTANT`, from the front (+x) and the master's side, a little
    above: the slave's arm in profile on the plane, the master left."""
    img, drawn = render(run_dir, t=INSTANT, width=width, height=height, lookat=None, azimuth=120.0,
                        elevation=-20.0, distance=1.7)
    _save_png(img, path)
    return drawn


def families_picture(run_dirs: dict[str, Path], path: Path, *, width: int = 300, height: int = 400) -> dict:
    """mdof_families.png: one close-up of the slave's tip on the plane per family at :data:`INSTANT`, side
    by side, each labelled with its architecture and |f_e|."""
    from PIL import Image, ImageDraw

    tiles, drawn = [], {}
    for arch, run_dir in run_dirs.items():
        # the camera on the slave's tip at that instant, from the side and a little above the plane
        _, d = render(run_dir, t=INSTANT, width=64, height=64, lookat=[0, 0, 0], azimuth=0, elevation=0,
                      distance=1.0, sides=())
        tip = d["tip"]["slave"]
        img, d = render(run_dir, t=INSTANT, width=width, height=height, lookat=tip - [0.0, 0.0, 0.02],
                        azimuth=150.0, elevation=-6.0, distance=0.3, sides=("slave",), scale=CLOSE_FORCE_SCALE)
        drawn[arch] = d
        tile = Image.fromarray(img)
        ImageDraw.Draw(tile).text((8, 6), f"{arch}\n|f_e| = {np.linalg.norm(d['force']['f_e']):.2f} N",
                                  fill=(0, 0, 0))
        tiles.append(tile)
    panel = Image.new("RGB", (width * len(tiles), height), (255, 255, 255))
    for i, tile in enumerate(tiles):
        panel.paste(tile, (i * width, 0))
    _save_png(np.asarray(panel), path)
    return drawn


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

    runs = {arch: run(args.work, arch) for arch in FAMILIES}
    run_dir = runs["pp"]
    args.out.mkdir(parents=True, exist_ok=True)
    written = [args.out / "mdof_scene.png", args.out / "mdof_families.png"]
    drawn = scene_picture(run_dir, written[0])
    print(f"mdof_scene.png at t = {INSTANT} s: f_e = {np.round(drawn['force']['f_e'], 3)} N, "
          f"f_h = {np.round(drawn['force']['f_h'], 3)} N")
    for arch, d in families_picture(runs, written[1]).items():
        print(f"mdof_families.png {arch}: f_e = {np.round(d['force']['f_e'], 3)} N")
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
