"""Controller synthesis by backpropagation through time through an emulator (paper sec. 4, 6)."""

from . import tasks as tasks  # registers the shipped tasks
from ._baselines import BASELINES as BASELINES
from ._baselines import run_baseline as run_baseline
from ._controller import Controller as Controller
from ._objective import Objective as Objective
from ._objective import Squares as Squares
from ._objective import actuator_work as actuator_work
from ._objective import effort as effort
from ._objective import final_state as final_state
from ._objective import forward_distance as forward_distance
from ._objective import goal_distance as goal_distance
from ._objective import speed_deviation as speed_deviation
from ._outputs import replay_summary as replay_summary
from ._outputs import result_summary as result_summary
from ._outputs import write_outputs as write_outputs
from ._refine import refine as refine
from ._refine_settings import REFINE_STREAM as REFINE_STREAM
from ._refine_settings import RefineSettings as RefineSettings
from ._replay import load_controller as load_controller
from ._replay import replay as replay
from ._replay import save_controller as save_controller
from ._solve import TaskProblem as TaskProblem
from ._solve import TaskResult as TaskResult
from ._solve import solve as solve
from ._synthesis import METHODS as METHODS
from ._synthesis import Synthesis as Synthesis
from ._synthesis import SynthesisSettings as SynthesisSettings
from ._synthesis import animation_function as animation_function
from ._synthesis import compile_synthesis as compile_synthesis
from ._synthesis import synthesise as synthesise
from ._task import TASKS as TASKS
from ._task import EmulatorSettings as EmulatorSettings
from ._task import Task as Task
from ._task import get_task as get_task
from ._task import register_task as register_task
from ._task import task_names as task_names
