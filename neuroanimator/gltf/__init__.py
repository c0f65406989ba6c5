"""Animations as binary glTF 2.0 (`.glb`), for any glTF viewer or 3D tool: the physical
model and its emulation side by side, the emulation offset sideways and tinted
(`write_glb`), read back with `read_glb_body_positions` and `read_glb_metadata`.

MuJoCo models become one node per body, keyed at the frame rate with the body's world pose
from forward kinematics, with their box, sphere, capsule, ellipsoid, cylinder, plane and
mesh geoms as meshes; the dolphin a skinned surface whose joints are its mass points.
Needs the `gltf` extra: pygltflib and trimesh (imported only when a file is written or read).
"""

from ._write import FORMAT_VERSION as FORMAT_VERSION
from ._write import check_available as check_available
from ._write import glb_bytes as glb_bytes
from ._write import read_glb_body_positions as read_glb_body_positions
from ._write import read_glb_metadata as read_glb_metadata
from ._write import write_glb as write_glb
