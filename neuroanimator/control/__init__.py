"""Controller synthesis by backpropagation through time through an emulator (paper sec. 4, 6)."""

from ._controller import Controller as Controller
from ._objective import Objective as Objective
from ._objective import Squares as Squares
from ._objective import actuator_work as actuator_work
from ._objective import effort as effort
from ._objective import final_state as final_state
from ._objective import forward_distance as forward_distance
from ._objective import goal_distance as goal_distance
from ._objective import speed_deviation as speed_deviation
from ._replay import load_controller as load_controller
from ._replay import replay as replay
from ._replay import save_controller as save_controller
from ._synthesis import METHODS as METHODS
from ._synthesis import Synthesis as Synthesis
from ._synthesis import animation_function as animation_function
from ._synthesis import compile_synthesis as compile_synthesis
from ._synthesis import synthesise as synthesise
from ._tasks import TASKS as TASKS
from ._tasks import Task as Task
from ._tasks import get_task as get_task
