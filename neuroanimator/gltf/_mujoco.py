"""A MuJoCo model's animation as glTF: one node per body, keyed with its world pose from
forward kinematics at every frame, and one child node per visible geom with its mesh."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
import pygltflib as g
import trimesh

from ..physics import MujocoModel
from ._document import Document

EMULATOR_RGBA = (0.25, 0.55, 1.0, 1.0)  # the videos' tint of the emulator's moving parts
INDICATOR_PREFIX = "flame:"  # firing indicators, drawn by the videos from the controls only
VISIBLE_GROUPS = 3  # MuJoCo's viewer shows geom groups 0, 1 and 2 by default
_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = (
    int(t) for t in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
                     mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX,
                     mujoco.mjtGeom.mjGEOM_MESH))


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions `(frames, 4)` with signs chosen so consecutive ones lie in one hemisphere."""
    q = q.copy()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def body_poses(m: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions `(frames, nbody, 3)` and quaternions (wxyz) of every body, and geom
    centres `(frames, ngeom, 3)`, by forward kinematics of each frame's `qpos`."""
    data = mujoco.MjData(m)
    positions = np.empty((len(qpos), m.nbody, 3))
    quaternions = np.empty((len(qpos), m.nbody, 4))
    geoms = np.empty((len(qpos), m.ngeom, 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        positions[i], quaternions[i], geoms[i] = data.xpos, data.xquat, data.geom_xpos
    return positions, quaternions, geoms


def _geom_mesh(m: mujoco.MjModel, geom: int, plane_half: float) -> trimesh.Trimesh | None:
    """The geom's surface in its own frame, or None for a kind that is not drawn (height fields)."""
    kind, size = int(m.geom_type[geom]), np.asarray(m.geom_size[geom], np.float64)
    if kind == _PLANE:
        hx, hy = (min(s, plane_half) if s > 0 else plane_half for s in size[:2])
        vertices = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])
        return trimesh.Trimesh(vertices, np.array([[0, 1, 2], [0, 2, 3]]), process=False)
    if kind == _SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == _ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        return trimesh.Trimesh(sphere.vertices * size, sphere.faces)
    if kind == _CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 8])
    if kind == _CYLINDER:
        return _flat(trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24))
    if kind == _BOX:
        return _flat(trimesh.creation.box(extents=2 * size))
    if kind == _MESH:
        mesh = int(m.geom_dataid[geom])
        v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
        return trimesh.Trimesh(np.asarray(m.mesh_vert[v0 : v0 + nv], np.float64), m.mesh_face[f0 : f0 + nf])
    return None


def _flat(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh with one vertex per face corner, so its normals are the faces' (sharp edges)."""
    mesh.unmerge_vertices()
    return mesh


def _colour(m: mujoco.MjModel, geom: int) -> tuple[float, ...]:
    material = int(m.geom_matid[geom])
    rgba = m.mat_rgba[material] if material >= 0 else m.geom_rgba[geom]
    return tuple(float(c) for c in rgba)


def _drawn(m: mujoco.MjModel, geom: int) -> bool:
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, geom) or ""
    return (not name.startswith(INDICATOR_PREFIX) and int(m.geom_group[geom]) < VISIBLE_GROUPS
            and _colour(m, geom)[3] > 0)


def _sideways(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """The horizontal direction to the right of the camera the videos use (`follow`, else
    `front`), so the two animations stand side by side as in the video; x without one."""
    for name in ("follow", "front"):
        camera = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if camera >= 0:
            data = mujoco.MjData(m)
            data.qpos[:] = qpos
            mujoco.mj_kinematics(m, data)
            mujoco.mj_comPos(m, data)
            mujoco.mj_camlight(m, data)
            right = np.asarray(data.cam_xmat[camera]).reshape(3, 3)[:, 0] * np.array([1.0, 1.0, 0.0])
            if np.linalg.norm(right) > 1e-6:
                return right / np.linalg.norm(right)
    return np.array([1.0, 0.0, 0.0])


def add_mujoco(document: Document, model: MujocoModel, views: list[tuple[str, np.ndarray]],
               ghosts: Sequence[tuple[Any, tuple[float, ...]]] = (), goal_reach: float = 0.0) -> dict:
    """Add every view `(name, state frames)` to `document`, each one group node of body nodes;
    the second view stands beside the first (its moving parts tinted). `ghosts` `(state,
    rgba)`: static copies of the model's moving parts at those states, in that colour, in
    every view (goal poses). The ground reaches every body's path and `goal_reach` m (goal
    markers) from the origin. Returns extras, with each view's group node, the physical root
    body's node (what a viewer follows) and the bounds of the bodies' motion."""
    m = model.mjmodel
    poses = [body_poses(m, model.qpos(frames)) for _, frames in views]
    direction = _sideways(m, model.qpos(views[0][1][0]))
    drawn = [geom for geom in range(m.ngeom) if _drawn(m, geom)]
    solid = [geom for geom in drawn if int(m.geom_type[geom]) != _PLANE]
    reach = np.concatenate([centres[:, solid] @ direction for _, _, centres in poses], axis=0)
    radius = m.geom_rbound[solid] if solid else np.zeros(0)
    span = float(np.max(reach + radius) - np.min(reach - radius)) if solid else 1.0
    distance = 1.25 * span + 0.25
    paths = max((float(np.abs(positions[:, 1:, :2]).max()) for positions, _, _ in poses if m.nbody > 1), default=0.0)
    ground = max(0.5 * distance, paths + 1.5, goal_reach + 1.5)
    meshes: dict[int, dict[str, int]] = {}
    skipped = []
    for geom in drawn:
        surface = _geom_mesh(m, geom, ground)
        if surface is None:
            skipped.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"geom{geom}")
            continue
        vertices = np.asarray(surface.vertices, np.float32)
        meshes[geom] = {
            "POSITION": document.accessor(vertices, target=g.ARRAY_BUFFER, bounds=True),
            "NORMAL": document.accessor(np.asarray(surface.vertex_normals, np.float32), target=g.ARRAY_BUFFER),
            "indices": document.accessor(np.asarray(surface.faces, np.uint32).reshape(-1),
                                         target=g.ELEMENT_ARRAY_BUFFER),
        }
    body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in range(m.nbody)]
    offsets, groups, follow = [], [], None
    ghost_poses = [(body_poses(m, model.qpos(np.asarray(state)[None])), rgba) for state, rgba in ghosts]
    for k, ((view, _), (positions, quaternions, _)) in enumerate(zip(views, poses)):
        offset = k * distance * direction
        offsets.append(offset.tolist())
        group = document.node(view, parent=0, translation=offset.tolist())
        groups.append(group)
        bodies = {0: group}
        for b in range(1, m.nbody):
            bodies[b] = document.node(f"{view}/{body_names[b]}", parent=group)
            document.animate(bodies[b], "translation", positions[:, b])
            document.animate(bodies[b], "rotation", _continuous(_wxyz_to_xyzw(quaternions[:, b])))
        if k == 0 and m.nbody > 1:
            follow = bodies[1]
        _add_geoms(document, m, meshes, bodies, view, lambda geom, body, k=k: (
            EMULATOR_RGBA if k > 0 and body > 0 else _colour(m, geom)))
        for j, ((ghost_positions, ghost_quaternions, _), rgba) in enumerate(ghost_poses):
            ghost = {b: document.node(f"{view}/goal{j}/{body_names[b]}", parent=group,
                                      translation=ghost_positions[0, b].tolist(),
                                      rotation=_wxyz_to_xyzw(ghost_quaternions[0, b]).tolist())
                     for b in range(1, m.nbody)}
            _add_geoms(document, m, {geom: v for geom, v in meshes.items() if m.geom_bodyid[geom] > 0}, ghost,
                       f"{view}/goal{j}", lambda geom, body, rgba=rgba: rgba)
    moving = np.concatenate([positions[:, 1:].reshape(-1, 3) + np.asarray(offset)
                             for (positions, _, _), offset in zip(poses, offsets)]) if m.nbody > 1 else np.zeros((1, 3))
    size = float(np.max(m.geom_rbound[solid])) if solid else 0.0
    return {"offsets": offsets, "bodies": body_names[1:], "skipped_geoms": skipped, "view_nodes": groups,
            "follow_node": follow, "bounds": {"min": (moving.min(0) - size).tolist(),
                                               "max": (moving.max(0) + size).tolist()}}


def _add_geoms(document: Document, m: mujoco.MjModel, meshes: dict[int, dict[str, int]], bodies: dict[int, int],
               prefix: str, colour) -> None:
    """A mesh node per stored geom under its body's node, coloured `colour(geom, body)`."""
    for geom, stored in meshes.items():
        body = int(m.geom_bodyid[geom])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"geom{geom}"
        material = document.material(colour(geom, body), double_sided=int(m.geom_type[geom]) == _PLANE)
        mesh = document.mesh(f"{prefix}/{name}", {"POSITION": stored["POSITION"], "NORMAL": stored["NORMAL"]},
                             stored["indices"], material)
        document.node(f"{prefix}/{name}", parent=bodies[body], mesh=mesh,
                      translation=[float(v) for v in m.geom_pos[geom]],
                      rotation=_wxyz_to_xyzw(np.asarray(m.geom_quat[geom], np.float64)).tolist())
