"""Benchmarks that reproduce the paper's Table 2 (speed) and Fig. 12 (fidelity) beside MuJoCo."""

from ._control import control_summary as control_summary
from ._control import run_control as run_control
from ._dolphin import DolphinSettings as DolphinSettings
from ._dolphin import dolphin_summary as dolphin_summary
from ._dolphin import run_dolphin as run_dolphin
from ._ecosystem import ECOSYSTEM_MODELS as ECOSYSTEM_MODELS
from ._ecosystem import ecosystem_summary as ecosystem_summary
from ._ecosystem import run_ecosystem as run_ecosystem
from ._fig12 import fig12_summary as fig12_summary
from ._run import BenchOptions as BenchOptions
from ._run import run_fig12 as run_fig12
from ._run import run_table2 as run_table2
from ._run import run_train as run_train
from ._run import train_summary as train_summary
from ._suite import MODELS as MODELS
from ._suite import EmulatorSpec as EmulatorSpec
from ._suite import cached_dataset as cached_dataset
from ._suite import default_spec as default_spec
from ._suite import task_emulator as task_emulator
from ._suite import trained_emulator as trained_emulator
from ._table2 import table2_summary as table2_summary
