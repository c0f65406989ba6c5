"""What `bench zoo` runs and its targets (the bench and its report section share them)."""

import math

ZOO_MODELS = ("half_cheetah", "hopper", "swimmer")
# One setting for every model: what a user gets from `train --model FILE.xml` at the zoo's size.
ZOO_SETTINGS = {"examples": 120_000, "hidden": 256, "max_epochs": 300, "patience": 40, "run_seconds": 5.0}
# The valid horizon's limits: the root's position error, any joint angle's.
ROOT_LIMIT_M = 0.1
JOINT_LIMIT_RAD = 0.2
TRAIN_TARGET_SECONDS = 600.0  # from an empty cache to a trained emulator, on 2 cores
SPEEDUP_TARGET = 100.0  # one trajectory
HORIZON_TARGET_SECONDS = 3.0
# `travel`: the gradient-free baselines on physics get this many times BPTT's synthesis time,
# and BPTT's open-loop replay is to go farther than the best of them.
TRAVEL_BASELINE_FACTOR = 10.0
# `travel` corrected with physical replays (`control travel --correct 10 --correct-iterations 20`):
# Adam's steps are small, so a correction round takes more of them than Levenberg-Marquardt's 5.
TRAVEL_CORRECT = {"correct": 10, "correct_iterations": 20}
# `travel` beyond its default goal: this many more headings from the task's own sampler (a seed
# stream of their own, `default_rng([seed, TRAVEL_HEADINGS_STREAM])`), planned from one start
# and from `TRAVEL_MORE_STARTS` side by side, each replayed open loop. One heading's
# outcome moves with float32 rounding anywhere upstream (the refinement's plans), so the same
# measure over several shows what a user's heading can expect.
TRAVEL_HEADINGS = 6
TRAVEL_HEADINGS_STREAM = 53
TRAVEL_MORE_STARTS = 6


def kept_share(row: dict) -> float | None:
    """A travel row's (or its `corrected` entry's) share of the plan's distance that physics
    travelled open loop, where the plan went somewhere (the task's `shortfall` is infinite for
    a plan that promised under a tenth of the body's size, and then this is None); rows written
    before the shortfall was recorded give the plain ratio."""
    shortfall = row.get("shortfall")
    if shortfall is None:
        return row["open_loop"] / row["planned"] if row["planned"] > 0 else None
    return 1.0 - shortfall if math.isfinite(shortfall) else None
# The batched speed-up: fewer trajectories than Table 2's, for models whose step costs MuJoCo
# tens of microseconds (gymnasium's hopper: 29 us; 1,024 x 2,000 steps would take half a minute).
ZOO_BATCH = 256
ZOO_BATCH_STEPS = 1000
