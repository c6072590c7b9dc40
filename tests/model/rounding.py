"""How far two correct evaluations of Eq. (9)'s fold may differ, from the conditioning.

γ = √det(JJᵀ) (or √det(JᵀJ) for a chain of fewer than six columns) and ∇γ go through a
Cholesky factorisation of that Gram matrix; two correct implementations that factorise or sum
in another order (the native kernel and the numpy path, one fold of chains side by side and a
chain's own two-step reference) round differently, by up to about ε·κ, κ the Gram matrix's
condition number: over 20 000 random chains of 1-10 columns (κ up to 5e10) the largest
|Δγ|/|γ| was 1.8 ε κ and the largest |Δ∇γ|/max(1, |∇γ|) 12.8 ε κ (measured). So the tests
compare to :func:`fold_tolerance`, 64 ε κ of the chain's own columns and at least 1e-12, and
only where that is at most :data:`CAP` (``hypothesis.assume``: ~0.3 % of random chains are
worse conditioned, κ > 7e5, where rounding alone reaches 1e-9 and a comparison could not tell
a wrong term's small effect from it). A wrong term is off by far more than that cap (the
tests that use it, broken on purpose, fail by 1e-3 to O(1)).
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume

#: The smallest tolerance (a well-conditioned chain).
FLOOR = 1e-12
#: The largest tolerance a comparison is made at (see the module doc).
CAP = 1e-8
#: Measured worst rounding: 12.8 ε κ (the gradient); 64 leaves a factor of 5.
FACTOR = 64


def conditioning(jac: np.ndarray) -> float:
    """κ of the chain's Gram matrix (JJᵀ, or JᵀJ with fewer than six columns): the squared
    ratio of J's largest to its smallest singular value; 1 for a rank-deficient chain, whose
    γ and ∇γ are exactly 0 on every path (the rank test)."""
    sv = np.linalg.svd(np.asarray(jac, dtype=float), compute_uv=False)
    if sv.size == 0 or sv[-1] <= 1e-8 * sv[0]:
        return 1.0
    return float(sv[0] / sv[-1]) ** 2


def fold_tolerance(*jacs: np.ndarray) -> float:
    """The tolerance of comparing two correct folds of these chains (each its own columns):
    ``FACTOR`` ε κ of the worst conditioned, at least :data:`FLOOR`; a hypothesis example
    whose tolerance would exceed :data:`CAP` is discarded (see the module doc)."""
    kappa = max((conditioning(j) for j in jacs), default=1.0)
    tol = max(FLOOR, FACTOR * float(np.finfo(float).eps) * kappa)
    assume(tol <= CAP)
    return tol
