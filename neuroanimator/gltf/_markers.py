"""Goal markers (`render.Marker`) as static glTF meshes inside every view, so the goal stands
beside each animation wherever the file is opened: a spot is a thin disc on the ground, an
arrow a shaft and a cone along its heading. Ghost poses are the model's own geoms, added by
the model's writer (`_mujoco.add_mujoco`)."""

from __future__ import annotations

import numpy as np
import pygltflib as g
import trimesh

from ..render import Marker
from ._document import Document

_LIFT = 0.01  # above the ground, so a marker is not hidden in the floor


def _surface(marker: Marker) -> trimesh.Trimesh:
    """The marker's surface in world coordinates (z up)."""
    if marker.kind == "spot":
        disc = trimesh.creation.cylinder(radius=marker.size, height=0.01, sections=48)
        disc.apply_translation([0.0, 0.0, 0.005])
        return disc
    length, radius = marker.size, max(0.02, 0.04 * marker.size)
    shaft = trimesh.creation.cylinder(radius=radius, height=0.75 * length, sections=16)
    shaft.apply_translation([0.0, 0.0, 0.375 * length])
    head = trimesh.creation.cone(radius=3 * radius, height=0.25 * length, sections=16)
    head.apply_translation([0.0, 0.0, 0.75 * length])
    arrow = trimesh.Trimesh(*_joined(shaft, head))
    # along +z, turned to lie along +x, then to the heading, lifted off the ground
    arrow.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    arrow.apply_transform(trimesh.transformations.rotation_matrix(marker.yaw, [0, 0, 1]))
    arrow.apply_translation([0.0, 0.0, 3 * radius + _LIFT])
    return arrow


def _joined(a: trimesh.Trimesh, b: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and faces of two meshes as one."""
    return (np.concatenate([a.vertices, b.vertices]),
            np.concatenate([a.faces, np.asarray(b.faces) + len(a.vertices)]))


def add_markers(document: Document, markers, groups: list[int]) -> int:
    """A node holding each spot and arrow marker under every view's group node (it moves with
    the view's offset). Returns the number of markers added per view."""
    shapes = [m for m in markers if m.kind in ("spot", "arrow")]
    for k, marker in enumerate(shapes):
        surface = _surface(marker)
        surface.unmerge_vertices()  # sharp edges: one normal per face
        vertices = np.asarray(surface.vertices, np.float32)
        mesh = document.mesh(f"goal/{marker.kind}{k}", {
            "POSITION": document.accessor(vertices, target=g.ARRAY_BUFFER, bounds=True),
            "NORMAL": document.accessor(np.asarray(surface.vertex_normals, np.float32), target=g.ARRAY_BUFFER),
        }, document.accessor(np.asarray(surface.faces, np.uint32).reshape(-1), target=g.ELEMENT_ARRAY_BUFFER),
            document.material(marker.rgba, double_sided=True))
        for group in groups:
            document.node(f"goal/{marker.kind}{k}", parent=group, mesh=mesh, translation=list(marker.position))
    return len(shapes)
