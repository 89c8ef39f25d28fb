"""Visual meshes of the rig, made with trimesh from the dimensions in the compiled model.

The physics model carries no visual geometry: the recordings ask for the meshes
(`rig_meshes`), which are built from the same compiled model's numerics, rotor sites and
body frames, so what MuJoCo simulates and what Rerun shows are the same geometry.  trimesh
is imported here, when a recording asks, never on a run's way to its first tick.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from quad3dof.core.errors import InputError

_GREY = (0.55, 0.57, 0.6, 1.0)
_DARK = (0.2, 0.2, 0.22, 1.0)
_CCW = (0.85, 0.35, 0.2, 0.55)  # rotor discs turning CCW seen from above
_CW = (0.2, 0.45, 0.85, 0.55)
_RING = (0.65, 0.62, 0.5, 1.0)


#: the MJCF's <custom> numerics the meshes are drawn from, and how many values each holds
DIMENSIONS = {"rotor_radius_m": 1, "arm_width_m": 1, "pod_radius_m": 1, "ring_radius_m": 2, "ring_tube_m": 1,
              "pivot_height_m": 1}


def dimensions(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """The drawing's dimensions [m] from the model's numerics, each checked present, long enough,
    finite and positive (`twin.model` checks them when it compiles a rig, so that a model the
    recording cannot draw is refused before a run, not after it).

    Raises:
        InputError: field "model <custom> numeric NAME".
    """
    out = {}
    for name, count in DIMENSIONS.items():
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        if nid < 0:
            raise InputError(f"model <custom> numeric {name!r}", f"present ({count} value{'s' * (count > 1)} [m])",
                             "missing")
        adr, size = model.numeric_adr[nid], model.numeric_size[nid]
        v = np.array(model.numeric_data[adr:adr + size], dtype=float)
        if size < count or not (np.all(np.isfinite(v[:count])) and np.all(v[:count] > 0)):
            raise InputError(f"model <custom> numeric {name!r}", f"{count} finite positive value{'s' * (count > 1)} "
                             "[m]", v.tolist())
        out[name] = v[:count]
    return out


@dataclasses.dataclass(frozen=True)
class BodyMesh:
    """One visual mesh in its body's frame.

    Attributes:
        body: the MuJoCo body name.
        name: the part's name (arm1, disc1, yaw_ring, ...).
        vertices: (n, 3) positions in the body frame [m].
        faces: (k, 3) vertex indices.
        rgba: colour, 4 floats in [0, 1].
    """

    body: str
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


def rig_meshes(model: mujoco.MjModel) -> list[BodyMesh]:
    """Arm, motor pod, rotor disc and blade, hub, ring, post and foot meshes of a compiled rig,
    each in its body's frame."""
    import trimesh  # a recording's dependency, not the simulation's

    out: list[BodyMesh] = []

    def add(body: str, name: str, mesh, rgba) -> None:
        out.append(BodyMesh(body=body, name=name, vertices=np.asarray(mesh.vertices, dtype=float),
                            faces=np.asarray(mesh.faces, dtype=np.int32), rgba=rgba))

    dims = dimensions(model)
    rotor_r, arm_w, pod_r = (float(dims[k][0]) for k in ("rotor_radius_m", "arm_width_m", "pod_radius_m"))
    ring_r, tube, height = dims["ring_radius_m"], float(dims["ring_tube_m"][0]), float(dims["pivot_height_m"][0])
    for i in range(1, 5):
        pos = np.array(model.site(f"rotor{i}").pos, dtype=float)  # in the quad body's frame
        arm_len = float(np.hypot(pos[0], pos[1]))
        arm = trimesh.creation.box(extents=(arm_len, arm_w, arm_w))
        tf = trimesh.transformations.rotation_matrix(np.arctan2(pos[1], pos[0]), (0, 0, 1))
        tf[:3, 3] = (pos[0] / 2, pos[1] / 2, 0.0)
        arm.apply_transform(tf)
        add("quad", f"arm{i}", arm, _GREY)
        pod = trimesh.creation.cylinder(radius=pod_r, height=abs(pos[2]) + arm_w, sections=24)
        pod.apply_translation((pos[0], pos[1], pos[2] / 2))
        add("quad", f"pod{i}", pod, _DARK)
        ccw = float(model.body(f"rotor{i}").quat[0]) == 0.0  # flipped body: spin vector up
        add(f"rotor{i}", f"disc{i}", trimesh.creation.cylinder(radius=rotor_r, height=0.004, sections=48),
            _CCW if ccw else _CW)
        # one blade marked so that the spin shows
        add(f"rotor{i}", f"blade{i}", trimesh.creation.box(extents=(rotor_r * 1.9, 0.012, 0.006)), _DARK)
    hub = trimesh.creation.cylinder(radius=0.05, height=0.03, sections=32)
    hub.apply_translation((0, 0, -0.015))
    add("quad", "hub", hub, _DARK)

    yaw_ring = trimesh.creation.torus(major_radius=ring_r[0], minor_radius=tube, major_sections=64, minor_sections=12)
    yaw_ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))  # circle in x-z
    yaw_ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1)))  # circle in y-z
    add("yaw_ring", "yaw_ring", yaw_ring, _GREY)
    add("pitch_ring", "pitch_ring", trimesh.creation.torus(major_radius=ring_r[1], minor_radius=tube,
                                                           major_sections=64, minor_sections=12), _RING)

    post = trimesh.creation.cylinder(radius=0.02, height=height - ring_r[0] - 2 * tube, sections=24)
    post.apply_translation((0, 0, ring_r[0] + 2 * tube + post.extents[2] / 2))
    add("base", "post", post, _DARK)  # the base frame is z down
    foot = trimesh.creation.cylinder(radius=0.25, height=0.02, sections=48)
    foot.apply_translation((0, 0, height - 0.01))
    add("base", "foot", foot, _DARK)
    return out
