"""Small articulated MJCF fixtures for the recording's 3D scene (the shipped device models are written
elsewhere): a 2-link planar arm (the master), a 3-link spatial arm with a sphere tip on a tilted plane (the
slave), and both in one model with the name prefixes ``master/`` and ``slave/``.

Every geom kind the scene draws appears once: box, capsule, sphere, cylinder, ellipsoid, plane (an
infinite one, size 0, and a finite one) and a mesh.
"""
from __future__ import annotations

import mujoco

#: 2-DoF planar arm: two hinges about z, links in the x-y plane, a stylus at the tip, site ``ee``.
PLANAR2 = """
<mujoco model="planar2">
  <worldbody>
    <geom name="{p}floor" type="plane" size="0 0 0.05" rgba="0.9 0.9 0.9 1" contype="0" conaffinity="0"/>
    <body name="{p}base" pos="0 0 0.05">
      <geom name="{p}base_box" type="box" size="0.05 0.05 0.05" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
      <body name="{p}link1" pos="0 0 0.07">
        <joint name="{p}j1" type="hinge" axis="0 0 1" damping="0.1"/>
        <geom name="{p}link1_geom" type="capsule" fromto="0 0 0 0.2 0 0" size="0.015" rgba="0.2 0.4 0.8 1"
              contype="0" conaffinity="0"/>
        <body name="{p}link2" pos="0.2 0 0">
          <joint name="{p}j2" type="hinge" axis="0 0 1" damping="0.1"/>
          <geom name="{p}link2_geom" type="capsule" fromto="0 0 0 0.15 0 0" size="0.012" rgba="0.2 0.4 0.8 1"
                contype="0" conaffinity="0"/>
          <geom name="{p}stylus" type="cylinder" pos="0.15 0 0.03" size="0.008 0.03" rgba="0.1 0.1 0.1 1"
                contype="0" conaffinity="0"/>
          <site name="{p}ee" pos="0.15 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

#: 3-DoF spatial arm (base yaw about z, shoulder and elbow about y, a pen-type device's kinematics) with a
#: sphere tip ``ee_tip`` (the only geom that collides) over a plane tilted 0.3 rad about x.
SPATIAL3 = """
<mujoco model="spatial3">
  <asset>
    <mesh name="{p}wedge" vertex="0 0 0  0.04 0 0  0 0.04 0  0 0 0.04"/>
  </asset>
  <worldbody>
    <geom name="{p}environment" type="plane" pos="0.25 0 0" quat="0.988771077936 0.149438132474 0 0" size="0.3 0.3 0.01"
          rgba="0.6 0.8 0.6 1" contype="2" conaffinity="1"/>
    <body name="{p}turret" pos="0 0 0.2">
      <joint name="{p}yaw" type="hinge" axis="0 0 1"/>
      <geom name="{p}turret_geom" type="cylinder" size="0.04 0.02" rgba="0.4 0.4 0.4 1" contype="0" conaffinity="0"/>
      <geom name="{p}wedge_geom" type="mesh" mesh="{p}wedge" pos="0 0.05 0" rgba="0.8 0.5 0.2 1" contype="0"
            conaffinity="0"/>
      <body name="{p}upper" pos="0 0 0.03">
        <joint name="{p}shoulder" type="hinge" axis="0 1 0"/>
        <geom name="{p}upper_geom" type="capsule" fromto="0 0 0 0.13335 0 0" size="0.012" rgba="0.8 0.3 0.2 1"
              contype="0" conaffinity="0"/>
        <body name="{p}lower" pos="0.13335 0 0" quat="0.980066577841 0 0.198669330795 0">
          <joint name="{p}elbow" type="hinge" axis="0 1 0"/>
          <geom name="{p}lower_geom" type="ellipsoid" pos="0.066 0 0" size="0.066 0.01 0.01" rgba="0.8 0.3 0.2 1"
                contype="0" conaffinity="0"/>
          <geom name="{p}ee_tip" type="sphere" pos="0.13335 0 0" size="0.01" rgba="0.1 0.1 0.1 1" contype="1"
                conaffinity="2" margin="{margin}"/>
          <site name="{p}ee" pos="0.13335 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def planar2(prefix: str = "") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(PLANAR2.format(p=prefix))


def spatial3(prefix: str = "", *, margin: float = 0.0) -> mujoco.MjModel:
    """``margin`` [m]: MuJoCo reports contacts up to that distance apart (``contact.dist`` > 0)."""
    return mujoco.MjModel.from_xml_string(SPATIAL3.format(p=prefix, margin=margin))


def combined() -> mujoco.MjModel:
    """Both arms in one model, names prefixed ``master/`` and ``slave/``, the slave 0.6 m along +y."""
    spec = mujoco.MjSpec()
    spec.modelname = "both"
    for prefix, xml, pos in (("master/", PLANAR2, (0.0, 0.0, 0.0)), ("slave/", SPATIAL3, (0.0, 0.6, 0.0))):
        child = mujoco.MjSpec.from_string(xml.format(p="", margin=0))
        frame = spec.worldbody.add_frame(pos=list(pos))
        spec.attach(child, frame=frame, prefix=prefix)
    return spec.compile()
