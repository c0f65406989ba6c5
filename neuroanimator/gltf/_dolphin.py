"""The dolphin's animation as glTF: its surface triangles as one skinned mesh, every vertex
bound to its own joint node (one per mass point), keyed with that point's position."""

from __future__ import annotations

import numpy as np
import pygltflib as g

from ..physics import NODES, DolphinModel
from ._document import Document

COLOURS = {"physical": (0.45, 0.5, 0.58, 1.0), "emulated": (0.25, 0.55, 1.0, 1.0)}  # the videos' colours


def surface(model: DolphinModel) -> np.ndarray:
    """The triangles `(F, 3)` drawn for the dolphin: the body, the fluke and the tail stock
    between the last ring and the fluke's root, as the videos draw them."""
    s = model.structure
    top, left, right = s.segments[-1][:3]
    root_left, root_right = s.segments[-1][3:5]
    stock = [[left, root_left, top], [right, top, root_right], [left, right, root_right], [left, root_right, root_left]]
    return np.concatenate([s.body_faces, s.fluke_faces, np.asarray(stock)]).astype(np.uint32)


def add_dolphin(document: Document, model: DolphinModel, views: list[tuple[str, np.ndarray]]) -> dict:
    """Add every view `(name, state frames)` to `document`: a group node holding a skinned
    mesh and its 23 joints; the second view stands beside the first along x. Returns extras."""
    nodes = [np.asarray(frames)[:, : 3 * NODES].reshape(len(frames), NODES, 3) for _, frames in views]
    xs = np.concatenate([x[..., 0].reshape(-1) for x in nodes])
    distance = float(xs.max() - xs.min()) + 1.0
    rest = np.asarray(model.structure.rest_positions, np.float64)
    joint_of = np.zeros((NODES, 4), np.uint16)  # vertex i follows joint i alone
    joint_of[:, 0] = np.arange(NODES)
    weights = np.zeros((NODES, 4), np.float32)
    weights[:, 0] = 1.0
    attributes = {
        "POSITION": document.accessor(rest.astype(np.float32), target=g.ARRAY_BUFFER, bounds=True),
        "JOINTS_0": document.accessor(joint_of, target=g.ARRAY_BUFFER),
        "WEIGHTS_0": document.accessor(weights, target=g.ARRAY_BUFFER),
    }
    indices = document.accessor(surface(model).reshape(-1), target=g.ELEMENT_ARRAY_BUFFER)
    inverse_bind = np.repeat(np.eye(4)[None], NODES, axis=0)
    inverse_bind[:, :3, 3] = -rest
    offsets, groups, follow = [], [], None
    for k, ((view, _), x) in enumerate(zip(views, nodes)):
        offset = [k * distance, 0.0, 0.0]
        offsets.append(offset)
        group = document.node(view, parent=0, translation=offset)
        groups.append(group)
        joints = []
        for i in range(NODES):
            joints.append(document.node(f"{view}/node{i}", parent=group))
            document.animate(joints[-1], "translation", x[:, i])
        follow = joints[0] if follow is None else follow        # No normals: the surface deforms, and viewers then compute flat normals per frame.
        mesh = document.mesh(f"{view}/dolphin", attributes, indices,
                             document.material(COLOURS.get(view, COLOURS["emulated"]), double_sided=True))
        document.node(f"{view}/dolphin", parent=group, mesh=mesh, skin=document.skin(joints, inverse_bind))
    moving = np.concatenate([x.reshape(-1, 3) + np.asarray(offset) for x, offset in zip(nodes, offsets)])
    return {"offsets": offsets, "bodies": [f"node{i}" for i in range(NODES)], "skipped_geoms": [],
            "view_nodes": groups, "follow_node": follow,
            "bounds": {"min": moving.min(0).tolist(), "max": moving.max(0).tolist()}}
