"""Operations on expression weights: neutralize, transfer from another fit.

Weights are (K,) float64 vectors over a model's ``expression_names``; the identity is never
touched (ICT's expression shapes are deltas added to the person's own identity, so the same
weights give each person their own version of the expression).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from faceedit.errors import ExpressionError


def neutral_weights(names: Sequence[str]) -> np.ndarray:
    """(K,) zeros: no expression (the identity alone)."""
    return np.zeros(len(names), np.float64)


def transfer_weights(other_fit, names: Sequence[str]) -> np.ndarray:
    """The expression of ``other_fit`` (a FitResult, of this photo or another) as (K,) float64 over
    ``names``, matched by shape name, clipped to [0, 1].  ExpressionError when the other fit names
    shapes this model lacks or has non-finite weights."""
    other_names = tuple(getattr(other_fit, "expression_names", ()))
    values = np.asarray(getattr(other_fit, "expression", ()), np.float64).reshape(-1)
    if len(other_names) != values.size or not other_names:
        raise ExpressionError(
            f"the other fit has {values.size} expression weights for {len(other_names)} shape names: not a fit to transfer from")
    if not np.all(np.isfinite(values)):
        raise ExpressionError("the other fit's expression weights are not finite numbers: fit that photo again")
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in other_names if n not in index]
    if missing:
        raise ExpressionError(
            f"the other fit was made with another face model: this model has no expression shape "
            f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}")
    out = np.zeros(len(names), np.float64)
    for n, v in zip(other_names, values):
        out[index[n]] = v
    return np.clip(out, 0.0, 1.0)
