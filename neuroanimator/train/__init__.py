"""Training emulators (paper sec. 3.5): one-step, hierarchical and rollout training, all on
one loop (`Budget`, `Problem`, `run`, `Checkpointer`)."""

from ._hierarchical import train_hierarchical as train_hierarchical
from ._loop import Budget as Budget
from ._loop import Checkpointer as Checkpointer
from ._loop import Problem as Problem
from ._loop import adam_over_budget as adam_over_budget
from ._loop import budget_schedule as budget_schedule
from ._loop import run as run
from ._loop import scale_by_budget as scale_by_budget
from ._loop import trainable_partition as trainable_partition
from ._rollout import ROLLOUT_SCALES as ROLLOUT_SCALES
from ._rollout import RolloutConfig as RolloutConfig
from ._rollout import train_multistep as train_multistep
from ._rollout import train_rollout as train_rollout
from ._train import METHODS as METHODS
from ._train import SELECTIONS as SELECTIONS
from ._train import TrainConfig as TrainConfig
from ._train import group_weights as group_weights
from ._train import optimizer as optimizer
from ._train import train as train
from ._train import training_record as training_record
from ._train import validation_loss as validation_loss
