"""The mesh shown in the 3D view, kept up to date incrementally (numpy only).

A slider move changes one expression weight; instead of re-evaluating the whole model
(100 identity + 53 expression modes) the vertices move by ``dw * expression_basis[k]``.
A full evaluation happens when the identity changes or many weights change at once.
"""

from __future__ import annotations

import numpy as np


class LiveMesh:
    """``vertices`` (N,3) float32 cm = neutral + identity . B_id + expression . B_exp."""

    FULL_AFTER = 8  # re-evaluate from scratch when more weights than this change

    def __init__(self, model) -> None:
        self.model = model
        self.identity = np.zeros(model.n_identity)
        self.expression = np.zeros(model.n_expression)
        self._base = np.array(model.neutral, np.float32, copy=True)
        self._vertices = self._base.copy()
        self._pending = None  # (identity, expression) of a set_weights not evaluated yet
        self._steps = 0

    @property
    def vertices(self) -> np.ndarray:
        """(N,3) float32 cm, evaluated now if a :meth:`set_weights` is pending."""
        if self._pending is not None:
            identity, expression = self._pending
            self._pending = None
            self._set_weights(identity, expression)
        return self._vertices

    def points(self, ids: np.ndarray) -> np.ndarray:
        """``vertices[ids]`` (k,3) float32, evaluated for those vertices only while a
        :meth:`set_weights` is pending (the photo overlays of a new fit need a few; the whole mesh
        waits for the 3D view's redraw)."""
        ids = np.asarray(ids, np.int64)
        if self._pending is None:
            return self._vertices[ids]
        identity, expression = self._pending
        m = self.model
        return (np.asarray(m.neutral[ids], np.float32) + _combine(identity, m.identity_basis[:, ids])
                + _combine(expression, m.expression_basis[:, ids])).astype(np.float32)

    def set_identity(self, identity: np.ndarray) -> None:
        """New identity weights (K_id,): recompute the base shape and the vertices."""
        self.vertices  # noqa: B018 - a pending set_weights first
        identity = np.asarray(identity, np.float64).ravel()
        if np.array_equal(identity, self.identity):
            return
        self.identity = identity.copy()
        self._base = self.model.neutral + _combine(identity, self.model.identity_basis)
        self._full()

    def set_weights(self, identity: np.ndarray, expression: np.ndarray) -> None:
        """New identity and expression at once (one full evaluation, made when :attr:`vertices` is
        next read)."""
        self._pending = (np.array(identity, np.float64).ravel(), np.array(expression, np.float64).ravel())

    def _set_weights(self, identity: np.ndarray, expression: np.ndarray) -> None:
        identity = np.asarray(identity, np.float64).ravel()
        expression = np.asarray(expression, np.float64).ravel()
        if not np.array_equal(identity, self.identity):
            self.identity = identity.copy()
            self._base = self.model.neutral + _combine(identity, self.model.identity_basis)
            self.expression = expression.copy()
            self._full()
        else:
            self.set_expression(expression)

    def set_expression(self, expression: np.ndarray) -> np.ndarray:
        """New expression weights (K_exp,) -> the ids of the shapes that changed."""
        self.vertices  # noqa: B018 - a pending set_weights first
        expression = np.asarray(expression, np.float64).ravel()
        delta = expression - self.expression
        changed = np.flatnonzero(np.abs(delta) > 1e-12)
        if changed.size == 0:
            return changed
        self.expression = expression.copy()
        if changed.size > self.FULL_AFTER or self._steps > 200:
            self._full()
        else:
            basis = self.model.expression_basis
            for k in changed:
                self._vertices += np.float32(delta[k]) * basis[k]
            self._steps += 1
        return changed

    def _full(self) -> None:
        self._vertices = self._base + _combine(self.expression, self.model.expression_basis)
        self._steps = 0


def _combine(weights: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """sum_k weights[k] * basis[k] -> (N,3) float32, one BLAS matrix-vector product (no copy of
    the basis, unlike selecting its non-zero rows)."""
    k = basis.shape[0]
    flat = basis.reshape(k, -1)
    return (np.asarray(weights, np.float32) @ flat).reshape(basis.shape[1:])
