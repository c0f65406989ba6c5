"""Emulators: a network wrapped in the paper's operators (sec. 3.1-3.2, Fig. 6, Fig. 9)."""

from ._checkpoint import check_checkpoint_matches as check_checkpoint_matches
from ._checkpoint import load_checkpoint as load_checkpoint
from ._checkpoint import save_checkpoint as save_checkpoint
from ._emulator import ACTIVATIONS as ACTIVATIONS
from ._emulator import Emulator as Emulator
from ._emulator import batched_rollout as batched_rollout
from ._transforms import AngleEmbedding as AngleEmbedding
from ._transforms import LocalFrame as LocalFrame
from ._transforms import NodeFrame as NodeFrame
from ._transforms import TDelta as TDelta
from ._transforms import TSigma as TSigma
from ._transforms import TZero as TZero
