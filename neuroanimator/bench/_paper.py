"""The paper's own numbers (its Table 2 and sec. 6), printed beside ours, and our targets.

Table 2: seconds for 20,000 physical timesteps on 1998 hardware, for the physical model and
for the emulators `N^25`, `N^50`, `N^100` (and `N^50` with regularisation for the dolphin).
"""

from __future__ import annotations

TABLE2_SECONDS = {
    "pendulum-passive": {"physical": 4.70, 25: 0.10, 50: 0.05, 100: 0.02},
    "pendulum-active": {"physical": 4.52, 25: 0.12, 50: 0.06, 100: 0.03},
    "truck": {"physical": 4.88, 50: 0.07},
    "lander": {"physical": 6.44, 50: 0.12},
    "dolphin": {"physical": 63.00, 50: 0.95, "50+regularisation": 2.48},
}

# Speed target: at least this multiple of the paper's speed-up.
TARGET_FACTOR = 2.5

# Fig. 12 targets: mean |error| over 60 s, and how flat it is across super timesteps (the
# paper's errors stay small and nearly the same for N^25, N^50 and N^100).
FIG12_MAX_MEAN_ERROR = 0.05
FIG12_MAX_SPREAD = 1.5
FIG12_TARGET_MODELS = ("pendulum-passive", "pendulum-active")  # the others: reported, no target

# The dolphin's shape bound: mean spring-length deviation from the physical model's
# over 60 s. The springs are 0.05-0.4 m long and a muscle shortens its springs by up to 30%,
# about 0.1 m; 0.02 m is a fifth of a full contraction, a wobble rather than a wrong shape.
DOLPHIN_SHAPE_BOUND = 0.02
# Its forward-distance target: within 10% of the physical model's over 60 s.
DOLPHIN_FORWARD_TOLERANCE = 0.10

# Training target: each pendulum emulator within this wall time on 2 cores.
TRAIN_MAX_SECONDS = 120.0


def paper_speedup(model: str, n) -> float | None:
    """The paper's Table 2 ratio physical / emulator, or None where it has no such row."""
    row = TABLE2_SECONDS.get(model)
    if row is None or n not in row:
        return None
    return row["physical"] / row[n]

# Controller synthesis (paper sec. 6): iterations the paper needed per task, and
# our targets.
CONTROL_PAPER_ITERATIONS = {"pendulum-reach": 20, "truck-park": 15, "lander-land": 15, "dolphin-swim": 20}
CONTROL_MAX_SECONDS = 2.0  # wall time per controller, compilation included (paper: under 10 s)
CONTROL_MIN_SPEEDUP = 100.0  # over the best gradient-free baseline on physics, same objective value
CONTROL_MIN_SUCCESS = 0.9  # share of random goals met on the physical model
# Random goals (of 20) met open loop on the physical model, per task: the long-rollout targets.
CONTROL_OPEN_LOOP_TARGETS = {"pendulum-reach": 19, "truck-park": 16, "lander-land": 14, "dolphin-swim": 20}
