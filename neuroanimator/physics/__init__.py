"""Physical models: the ground truth that emulators learn (paper sec. 3.6).

Every model answers `AbstractModel`; its `Layout` says what its state and inputs are and
names its local frame `T_0` (`AbstractFrame`: `TZero`, `LocalFrame`, `PlanarFrame`, `NodeFrame`).
"""

from ._base import Group as Group
from ._base import Layout as Layout
from ._base import check_inputs as check_inputs
from ._base import every_super_step as every_super_step
from ._base import hold as hold
from ._base import normalise_quaternions as normalise_quaternions
from ._base import state_groups as state_groups
from ._base import state_scale_by_group as state_scale_by_group
from ._base import wrap_angle_differences as wrap_angle_differences
from ._dolphin import NODES as NODES
from ._dolphin import DolphinModel as DolphinModel
from ._frames import AbstractFrame as AbstractFrame
from ._frames import LocalFrame as LocalFrame
from ._frames import NodeFrame as NodeFrame
from ._frames import PlanarFrame as PlanarFrame
from ._frames import TZero as TZero
from ._frames import frame_from_json as frame_from_json
from ._inputs import INPUT_FAMILIES as INPUT_FAMILIES
from ._inputs import check_input_families as check_input_families
from ._inputs import smooth_random_inputs as smooth_random_inputs
from ._model import AbstractModel as AbstractModel
from ._mujoco import MujocoModel as MujocoModel
from ._mujoco import check_run_band as check_run_band
from ._registry import load_model as load_model
from ._registry import model_names as model_names
from ._registry import register_mjcf as register_mjcf
from ._registry import register_model as register_model
from ._rigid import LANDER_REST_HEIGHT as LANDER_REST_HEIGHT
from ._rigid import TRUCK_REST_HEIGHT as TRUCK_REST_HEIGHT
from ._segments import Segments as Segments
from ._springs import SpringRegulariser as SpringRegulariser
from ._springs import spring_network_forces as spring_network_forces
