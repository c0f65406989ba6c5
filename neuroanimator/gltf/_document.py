"""A small builder of binary glTF 2.0 documents over pygltflib: one buffer, accessors
packed 4-byte aligned, materials shared by colour, one animation of node keyframes."""

from __future__ import annotations

from typing import Any

import numpy as np
import pygltflib as g

# glTF is y-up, MuJoCo and the dolphin are z-up: the scene's root turns z into y
# (-90 degrees about x), so every node below it keeps the model's own coordinates.
Z_UP_TO_Y_UP = [-float(np.sqrt(0.5)), 0.0, 0.0, float(np.sqrt(0.5))]

_COMPONENT = {np.dtype(np.float32): g.FLOAT, np.dtype(np.uint32): g.UNSIGNED_INT,
              np.dtype(np.uint16): g.UNSIGNED_SHORT}
_TYPE = {1: g.SCALAR, 3: g.VEC3, 4: g.VEC4, 16: g.MAT4}


class Document:
    """A glTF document being built; `glb()` returns the finished `.glb` bytes."""

    def __init__(self, extras: dict[str, Any]):
        self.gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="neuroanimator", extras=extras),
                            scene=0, scenes=[g.Scene(nodes=[])], buffers=[g.Buffer(byteLength=0)])
        self._blob = bytearray()
        self._materials: dict[tuple, int] = {}
        self._samplers: list[g.AnimationSampler] = []
        self._channels: list[g.AnimationChannel] = []
        self._times: int | None = None

    def accessor(self, array: np.ndarray, *, target: int | None = None, bounds: bool = False) -> int:
        """Store `array` (`(count,)` or `(count, k)`: float32, uint32 or uint16) and return its accessor."""
        array = np.ascontiguousarray(array)
        while len(self._blob) % 4:
            self._blob.append(0)
        view = len(self.gltf.bufferViews)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(self._blob), byteLength=array.nbytes,
                                                  target=target))
        self._blob += array.tobytes()
        width = 1 if array.ndim == 1 else int(np.prod(array.shape[1:]))
        flat = array.reshape(len(array), width)
        extra: dict[str, Any] = {}
        if bounds:
            extra = {"min": flat.min(0).tolist(), "max": flat.max(0).tolist()}
        self.gltf.accessors.append(g.Accessor(bufferView=view, componentType=_COMPONENT[array.dtype],
                                              count=len(array), type=_TYPE[width], **extra))
        return len(self.gltf.accessors) - 1

    def material(self, rgba: tuple[float, ...], *, double_sided: bool = False) -> int:
        """A matte material of colour `rgba`, shared by every primitive of that colour."""
        key = (*(round(float(c), 4) for c in rgba), double_sided)
        if key not in self._materials:
            colour = [float(c) for c in key[:4]]
            self.gltf.materials.append(g.Material(
                pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=colour, metallicFactor=0.0,
                                                            roughnessFactor=0.8),
                alphaMode=g.BLEND if colour[3] < 1.0 else g.OPAQUE, doubleSided=double_sided))
            self._materials[key] = len(self.gltf.materials) - 1
        return self._materials[key]

    def mesh(self, name: str, attributes: dict[str, int], indices: int, material: int) -> int:
        """A one-primitive triangle mesh of stored accessors."""
        self.gltf.meshes.append(g.Mesh(name=name, primitives=[g.Primitive(
            attributes=g.Attributes(**attributes), indices=indices, material=material)]))
        return len(self.gltf.meshes) - 1

    def node(self, name: str, *, parent: int | None = None, **fields: Any) -> int:
        """A node (translation, rotation xyzw, mesh, skin, ...) under `parent` or the scene."""
        self.gltf.nodes.append(g.Node(name=name, **fields))
        index = len(self.gltf.nodes) - 1
        if parent is None:
            self.gltf.scenes[0].nodes.append(index)
        else:
            self.gltf.nodes[parent].children.append(index)
        return index

    def keyframe_times(self, times: np.ndarray) -> None:
        """The times (s) of every keyframe that `animate` stores afterwards."""
        self._times = self.accessor(np.asarray(times, np.float32), bounds=True)

    def animate(self, node: int, path: str, values: np.ndarray) -> None:
        """Linear keyframes of `node`'s `translation` `(frames, 3)` or `rotation` `(frames, 4)`, xyzw,
        at the `keyframe_times`."""
        assert self._times is not None, "keyframe_times comes first"
        output = self.accessor(values.astype(np.float32))
        self._samplers.append(g.AnimationSampler(input=self._times, output=output, interpolation=g.LINEAR))
        self._channels.append(g.AnimationChannel(sampler=len(self._samplers) - 1,
                                                 target=g.AnimationChannelTarget(node=node, path=path)))

    def skin(self, joints: list[int], inverse_bind: np.ndarray) -> int:
        """A skin over `joints` with their inverse bind matrices `(joints, 4, 4)` (row-major)."""
        matrices = np.transpose(inverse_bind, (0, 2, 1)).reshape(len(joints), 16).astype(np.float32)
        self.gltf.skins.append(g.Skin(joints=joints, inverseBindMatrices=self.accessor(matrices)))
        return len(self.gltf.skins) - 1

    def glb(self, animation: str) -> bytes:
        """The finished document as `.glb` bytes, its keyframes in one animation named `animation`."""
        if self._channels:
            self.gltf.animations.append(g.Animation(name=animation, samplers=self._samplers,
                                                    channels=self._channels))
        while len(self._blob) % 4:
            self._blob.append(0)
        self.gltf.buffers[0].byteLength = len(self._blob)
        self.gltf.set_binary_blob(bytes(self._blob))
        return b"".join(self.gltf.save_to_bytes())
