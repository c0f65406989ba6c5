"""Training emulators (paper sec. 3.5)."""

from ._rollout import train_rollout as train_rollout
from ._train import METHODS as METHODS
from ._train import TrainConfig as TrainConfig
from ._train import train as train
from ._train import validation_loss as validation_loss
