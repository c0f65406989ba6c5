"""Physical models: the ground truth that emulators learn (paper sec. 3.6)."""

from ._base import Group as Group
from ._base import Layout as Layout
from ._base import Stepper as Stepper
from ._base import check_inputs as check_inputs
from ._base import hold as hold
from ._base import wrap_angle_differences as wrap_angle_differences
from ._mujoco import MujocoModel as MujocoModel
from ._registry import load_model as load_model
from ._registry import model_names as model_names
from ._registry import register_model as register_model
