"""Every sampling and peak-search tolerance of the solver and the twin, named once.

The closed form (`solver.peaks`), the batched designs (`solver.batch`), the time integration
(`solver.integrate`) and the optimisers' casadi twin (`optim.twin`) all take their grids from
`samples` and their thresholds from here. Where two paths use different values, the name
says which path (``BATCH_``, ``TWIN_``) and the comment says why. `solver.accuracy` reports
them all: together with the version, they decide whether a stored result can be reused.
"""

from __future__ import annotations

import math

# --- grids -------------------------------------------------------------------------------
#: Samples per period of the highest significant frequency on every fine grid: the closed
#: form's dense pass, the batch's fine windows and the time integration's scan.
SAMPLES_PER_PERIOD = 12
#: Samples per period on the twin's grid: an exchange set that the verified peaks refine, so
#: coarser than the fine grids.
TWIN_SAMPLES_PER_PERIOD = 10
#: Samples per period of the cut rate on the closed form's coarse grid.
COARSE_SAMPLES_PER_PERIOD = 16
#: The same on the batch's coarse grid: its bounds are per design, and a medium level prunes
#: the intervals before the fine one, so a coarser grid pays.
BATCH_COARSE_SAMPLES_PER_PERIOD = 8
#: Fewest samples on any grid.
MIN_SAMPLES = 16
#: Largest number of samples on one segment of the closed form, coarse or dense (time bound).
MAX_GRID = 400_000
#: Most cells ``exp(s_k t_j)`` of a segment's dense grid (64 MB); past it the flagged
#: intervals are split, each with a shorter grid (many modes make many terms).
GRID_CELLS = 1 << 22
#: The same per batched grid (a chunk of designs shares it: memory bound).
BATCH_MAX_GRID = 200_000

# --- the cut between sampled terms and bounded ones --------------------------------------
#: The terms above the coarse grid's cut rate hold at most this fraction of a channel's (or
#: a design's) total amplitude; they are bounded, not sampled.
TAIL = 3e-2
#: The twin's grid leaves out base-motion terms holding at most this fraction.
TWIN_TAIL = 1e-2
#: Terms below this fraction of a channel's total amplitude do not set the dense step.
SIGNIFICANT = 1e-9
#: The batch's fine step resolves every term but a tail whose amplitudes sum to at most this
#: fraction of a lower bound of the design's peak: the refinement may settle that much low.
FINE_TAIL = 1e-5

# --- refinement ----------------------------------------------------------------------------
#: Newton iterations at most in the closed form's refinement (they stop at convergence).
NEWTON_STEPS = 30
#: Local maxima of dense samples within this fraction of the best are a peak's rivals.
CANDIDATE_RATIO = 0.9
#: Candidates refined per channel and segment at most: closed form, time integration.
MAX_CANDIDATES = 12
INTEGRATE_CANDIDATES = 8


def samples(length: float, omega: float, per_period: int, most: int | None = None) -> int:
    """Samples of a uniform grid over `length` (s) with `per_period` per period of the
    frequency `omega` (rad/s), both ends included: at least `MIN_SAMPLES`, at most `most`."""
    n = max(MIN_SAMPLES, math.ceil(length * omega * per_period / (2.0 * math.pi)) + 1)
    return n if most is None else min(most, n)


#: First collocation step times the fastest significant frequency (`solver.collocation`), rad.
COLLOCATION_STEP = 0.4
#: The collocation halves its step until its peaks' estimated relative error is below this.
COLLOCATION_RTOL = 1e-7
