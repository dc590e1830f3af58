"""Derived URDFs: a robot's bundled URDF plus what the description adds (the suction cup), written once
into the cache directory with absolute mesh paths (SAPIEN resolves relative ones against the file)."""
from __future__ import annotations

import hashlib
import os

from ..geometry.sapien_shapes import cache_dir

CUP_LINK = "suction_cup"
"""The link of the suction cup's collision cylinder in a derived URDF."""


def suction_urdf(desc) -> str:
    """Path of the robot's URDF with two links added at the flange: ``suction_cup`` (a cylinder of the
    cup's radius and length along the flange's z axis) and the TCP link at the cup's lip."""
    src_path = desc.source_urdf()
    src = src_path.read_text()
    mesh_dir = (src_path.parent / "meshes").resolve()
    text = src.replace('filename="meshes/', f'filename="{mesh_dir}/')
    r, length = desc.suction.cup_radius, desc.suction.cup_length
    cup = f"""
  <link name="{CUP_LINK}">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 {length / 2}"/>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
    <collision>
      <origin rpy="0 0 0" xyz="0 0 {length / 2}"/>
      <geometry><cylinder radius="{r}" length="{length}"/></geometry>
    </collision>
  </link>
  <joint name="joint_suction_cup" type="fixed">
    <origin rpy="0 0 0" xyz="0 0 0"/>
    <parent link="{desc.flange}"/>
    <child link="{CUP_LINK}"/>
  </joint>
  <link name="{desc.tcp_link}"/>
  <joint name="joint_{desc.tcp_link}" type="fixed">
    <origin rpy="0 0 0" xyz="0 0 {length}"/>
    <parent link="{CUP_LINK}"/>
    <child link="{desc.tcp_link}"/>
  </joint>
</robot>"""
    # No visual for the cup: primitive visuals need a render device even when nothing renders.
    text = text.replace("</robot>", cup)
    key = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = cache_dir() / "robots" / f"{desc.uid}_{key}.urdf"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)
