"""Gymnasium environments whose dynamics are trained emulators (an extra: `pip install
neuroanimator[gym]`).

- `EmulatorEnv`: one environment; a step is one super timestep of the emulator, compiled.
- `EmulatorVectorEnv`: a batch of them stepped in one compiled, batched call, with
  gymnasium's autoreset modes.
- Importing this package registers `neuroanimator/PendulumActive-v0`, `neuroanimator/Lander-v0`,
  `neuroanimator/Truck-v0` and `neuroanimator/Dolphin-v0` (`ENVIRONMENTS`: each a model and its
  control task, which gives the reward). `gymnasium.make(id, checkpoint=PATH)` runs on that
  emulator; without one, a small default emulator is trained once and cached
  (`default_checkpoint`, `cache_dir`).
- `env_steps_per_second`: the environments' speed against MuJoCo's.
"""

from ._bench import env_steps_per_second as env_steps_per_second
from ._defaults import CACHE_VARIABLE as CACHE_VARIABLE
from ._defaults import DEFAULT_TRAINING as DEFAULT_TRAINING
from ._defaults import cache_dir as cache_dir
from ._defaults import default_checkpoint as default_checkpoint
from ._defaults import default_settings as default_settings
from ._env import EmulatorEnv as EmulatorEnv
from ._registry import ENVIRONMENTS as ENVIRONMENTS
from ._registry import register_environments as register_environments
from ._vector import EmulatorVectorEnv as EmulatorVectorEnv

register_environments()
