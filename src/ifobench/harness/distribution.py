"""Distribution match: how far the states a policy visits are from those the scripted expert visits on the same goal.

Each state is reduced to the positions Meta-World 3.1.1 puts in its observation, in metres: the hand (end
effector) at ``obs[0:3]`` and the first object at ``obs[4:7]``, a 6-d point (``obs[36:39]`` is the goal, the same
for both). An episode's distance is the exact earth mover's distance between the uniform distributions over its
``HORIZON`` states after each step and the expert's on the same goal (the reset state is the same for both and left
out), with the Euclidean ground cost:

    W1 = min_P sum_ij P_ij |x_i - y_j|,  P >= 0, sum_j P_ij = 1/n, sum_i P_ij = 1/m

solved by POT's network simplex (``ot.emd2``). Positions in metres, not standardised: a withdrawn prototype divided
each of the 39 dimensions by the expert's std, so the dimensions the expert barely moves dominated and BC read worse
than random.
"""

from __future__ import annotations

import numpy as np

POSITION_SLOTS = np.r_[0:3, 4:7]
"""hand xyz and first object xyz in Meta-World's 39-d observation"""


def positions(obs: np.ndarray) -> np.ndarray:
    """The hand's and the first object's positions (metres) of observations ``[..., 39]``, as ``[..., 6]``."""
    return obs[..., POSITION_SLOTS]


def w1(x: np.ndarray, y: np.ndarray) -> float:
    """Exact W1 between the uniform distributions over the rows of ``x`` and of ``y``, Euclidean ground cost.

    The cost matrix comes from scipy's ``cdist`` (``backend="scipy"``), which subtracts coordinates, rather than POT's
    default |x|^2 + |y|^2 - 2 x.y: that one cancels to about 1e-8 m between equal points and sums in the BLAS
    kernel's order, so the expert's distance to itself would not be 0 nor the same on every CPU."""
    import ot  # imports torch: only where a distance is measured

    cost = ot.dist(x, y, metric="euclidean", backend="scipy")
    distance, log = ot.emd2(ot.unif(len(x)), ot.unif(len(y)), cost, numItermax=10**7, log=True)
    if log["warning"] is not None:
        raise RuntimeError(f"W1: the network simplex did not reach the optimum ({log['warning']})")
    return float(distance)
