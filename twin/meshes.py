"""Visual meshes of the rig, made with trimesh from the dimensions in the MJCF.

The meshes are added to the MjSpec as visual-only geoms (no contact, no mass), and the
recordings read them back from the compiled model (`model_meshes`), so what MuJoCo
simulates and what Rerun shows are the same geometry.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import trimesh

_VISUAL_GROUP = 1
_GREY = (0.55, 0.57, 0.6, 1.0)
_DARK = (0.2, 0.2, 0.22, 1.0)
_CCW = (0.85, 0.35, 0.2, 0.55)  # rotor discs turning CCW seen from above
_CW = (0.2, 0.45, 0.85, 0.55)


def _numeric(spec: mujoco.MjSpec, name: str) -> list[float]:
    return list(spec.numeric(name).data)


def _add(spec: mujoco.MjSpec, body: mujoco.MjsBody, name: str, mesh: trimesh.Trimesh, rgba) -> None:
    spec.add_mesh(name=name, uservert=mesh.vertices.astype(float).ravel().tolist(),
                  userface=mesh.faces.astype(int).ravel().tolist())
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, contype=0, conaffinity=0,
                  group=_VISUAL_GROUP, rgba=list(rgba), mass=0)


def add_visuals(spec: mujoco.MjSpec) -> None:
    """Add arm, motor pod, rotor disc, ring and stand meshes to the spec (in place)."""
    rotor_r = _numeric(spec, "rotor_radius_m")[0]
    arm_w = _numeric(spec, "arm_width_m")[0]
    pod_r = _numeric(spec, "pod_radius_m")[0]
    ring_r = _numeric(spec, "ring_radius_m")
    tube = _numeric(spec, "ring_tube_m")[0]
    height = _numeric(spec, "pivot_height_m")[0]

    quad = spec.body("quad")
    for i in range(1, 5):
        site = spec.site(f"rotor{i}")
        pos = np.array(site.pos, dtype=float)
        arm_len = float(np.hypot(pos[0], pos[1]))
        arm = trimesh.creation.box(extents=(arm_len, arm_w, arm_w))
        heading = np.arctan2(pos[1], pos[0])
        tf = trimesh.transformations.rotation_matrix(heading, (0, 0, 1))
        tf[:3, 3] = (pos[0] / 2, pos[1] / 2, 0.0)
        arm.apply_transform(tf)
        _add(spec, quad, f"arm{i}", arm, _GREY)
        pod = trimesh.creation.cylinder(radius=pod_r, height=abs(pos[2]) + arm_w, sections=24)
        pod.apply_translation((pos[0], pos[1], pos[2] / 2))
        _add(spec, quad, f"pod{i}", pod, _DARK)
        disc = trimesh.creation.cylinder(radius=rotor_r, height=0.004, sections=48)
        # mark one blade so that the spin shows
        blade = trimesh.creation.box(extents=(rotor_r * 1.9, 0.012, 0.006))
        rotor_body = spec.body(f"rotor{i}")
        ccw = np.array(rotor_body.quat, dtype=float)[0] == 0.0  # flipped body: spin vector up
        _add(spec, rotor_body, f"disc{i}", disc, _CCW if ccw else _CW)
        _add(spec, rotor_body, f"blade{i}", blade, _DARK)
    hub = trimesh.creation.cylinder(radius=0.05, height=0.03, sections=32)
    hub.apply_translation((0, 0, -0.015))
    _add(spec, quad, "hub", hub, _DARK)

    yaw_ring = trimesh.creation.torus(major_radius=ring_r[0], minor_radius=tube, major_sections=64, minor_sections=12)
    yaw_ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))  # circle in x-z
    yaw_ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1)))  # circle in y-z
    _add(spec, spec.body("yaw_ring"), "yaw_ring", yaw_ring, _GREY)
    pitch_ring = trimesh.creation.torus(major_radius=ring_r[1], minor_radius=tube, major_sections=64, minor_sections=12)
    _add(spec, spec.body("pitch_ring"), "pitch_ring", pitch_ring, (0.65, 0.62, 0.5, 1.0))

    base = spec.body("base")  # z down
    post = trimesh.creation.cylinder(radius=0.02, height=height - ring_r[0] - 2 * tube, sections=24)
    post.apply_translation((0, 0, ring_r[0] + 2 * tube + post.extents[2] / 2))
    _add(spec, base, "post", post, _DARK)
    foot = trimesh.creation.cylinder(radius=0.25, height=0.02, sections=48)
    foot.apply_translation((0, 0, height - 0.01))
    _add(spec, base, "foot", foot, _DARK)


@dataclasses.dataclass(frozen=True)
class BodyMesh:
    """One visual mesh in its body's frame.

    Attributes:
        body: the MuJoCo body name.
        name: the geom name.
        vertices: (n, 3) positions in the body frame [m].
        faces: (k, 3) vertex indices.
        rgba: colour, 4 floats in [0, 1].
    """

    body: str
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


def model_meshes(model: mujoco.MjModel) -> list[BodyMesh]:
    """Read every mesh geom back from a compiled model, in its body's frame."""
    out = []
    for g in range(model.ngeom):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mid = model.geom_dataid[g]
        adr, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fadr, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        verts = np.array(model.mesh_vert[adr:adr + n], dtype=float)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.geom_quat[g])
        verts = verts @ mat.reshape(3, 3).T + model.geom_pos[g]
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])
        red, green, blue, alpha = (float(c) for c in model.geom_rgba[g])
        out.append(BodyMesh(body=body, name=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g),
                            vertices=verts, faces=np.array(model.mesh_face[fadr:fadr + nf], dtype=np.int32),
                            rgba=(red, green, blue, alpha)))
    return out
