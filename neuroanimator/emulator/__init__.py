"""Emulators: networks wrapped in the paper's operators (sec. 3.1-3.3, Fig. 6, Fig. 7, Fig. 9).

Every emulator answers `AbstractEmulator`: the monolithic `Emulator` and the
`HierarchicalEmulator`. Their `T_0` is the physical model's frame (`physics.AbstractFrame`).
"""

from ..physics import LocalFrame as LocalFrame
from ..physics import NodeFrame as NodeFrame
from ..physics import SpringRegulariser as SpringRegulariser
from ..physics import TZero as TZero
from ._base import BATCHED_COMPILER_OPTIONS as BATCHED_COMPILER_OPTIONS
from ._base import CHUNK_TRAJECTORIES as CHUNK_TRAJECTORIES
from ._base import MIN_CHUNK as MIN_CHUNK
from ._base import AbstractEmulator as AbstractEmulator
from ._base import batch_chunks as batch_chunks
from ._base import batched_compiler_options as batched_compiler_options
from ._base import batched_rollout as batched_rollout
from ._base import run_chunks as run_chunks
from ._base import split_batch as split_batch
from ._checkpoint import EMULATOR_KINDS as EMULATOR_KINDS
from ._checkpoint import check_checkpoint_matches as check_checkpoint_matches
from ._checkpoint import emulator_metadata as emulator_metadata
from ._checkpoint import load_checkpoint as load_checkpoint
from ._checkpoint import save_checkpoint as save_checkpoint
from ._checkpoint import tree_from_arrays as tree_from_arrays
from ._checkpoint import tree_to_arrays as tree_to_arrays
from ._emulator import ACTIVATIONS as ACTIVATIONS
from ._emulator import HIDDEN_ALIGNMENT as HIDDEN_ALIGNMENT
from ._emulator import Emulator as Emulator
from ._emulator import InputMajorLinear as InputMajorLinear
from ._emulator import input_major as input_major
from ._ensemble import Ensemble as Ensemble
from ._hierarchical import HierarchicalEmulator as HierarchicalEmulator
from ._members import Members as Members
from ._transforms import ROUNDING_SPAN as ROUNDING_SPAN
from ._transforms import AngleEmbedding as AngleEmbedding
from ._transforms import TDelta as TDelta
from ._transforms import TSigma as TSigma
