"""The linear identity x expression face model every other module works with.

Conventions (see docs/ARCHITECTURE.md):

- model space: centimetres, +y up, +z toward the viewer, +x toward the
  subject's left (so the subject's right eye has x < 0);
- ``identity`` weights (K_id,) are in units of each mode's standard deviation
  (ICT's identity OBJs are the neutral mesh displaced by one standard deviation);
- ``expression`` weights (K_exp,) are blendshape weights in [0, 1].

A mesh is ``neutral + sum_k identity[k] * identity_basis[k]
+ sum_j expression[j] * expression_basis[j]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_LANDMARKS = 68
# iBUG 68-point groups (0-based, inclusive ranges as Python slices)
CONTOUR = tuple(range(0, 17))
INNER = tuple(range(17, 68))


@dataclass(frozen=True)
class LinearBasis:
    """A linear shape model restricted to some vertices: what the fitter evaluates.

    ``neutral`` (n,3) cm, ``identity`` (K_id, n, 3) cm per std, ``expression``
    (K_exp, n, 3) cm per unit weight, all float64 so the fitter's gradients are exact.
    """

    vertex_ids: np.ndarray
    neutral: np.ndarray
    identity: np.ndarray
    expression: np.ndarray

    def vertices(self, identity: np.ndarray | None = None, expression: np.ndarray | None = None) -> np.ndarray:
        """Evaluate the restricted mesh -> (n,3) cm, float64."""
        out = self.neutral.copy()
        if identity is not None:
            out += np.tensordot(np.asarray(identity, np.float64), self.identity, axes=1)
        if expression is not None:
            out += np.tensordot(np.asarray(expression, np.float64), self.expression, axes=1)
        return out


@dataclass
class FaceModel:
    """An identity x expression blendshape face model with its annotations.

    Attributes (N vertices, F triangles, T texture coordinates):
      neutral (N,3) float32 cm; identity_basis (K_id,N,3) float32; expression_basis (K_exp,N,3) float32;
      expression_names tuple of K_exp ARKit-style names; triangles (F,3) int32 vertex ids;
      uv_coords (T,2) float32, UDIM-style tiles: u in [k, k+1) on tile k (ICT: face and eyes 0,
      back of the head 1, gums and tongue 2, teeth 3, lacrimal fluid 4-5, eyelashes 6), v in [0,1];
      triangle_uvs (F,3) int32 ids into uv_coords;
      landmark_vertices (68,) int64 iBUG-order vertex ids;
      jawline_right / jawline_left (8,), *_extended (17,) vertex ids (ICT README lists);
      vertex_masks {name: (N,) bool} (face, narrow_face, head_neck, eyes, mouth_interior, teeth, ...);
      symmetry (N,) int64: index of each vertex's mirror partner (x -> -x).
    """

    neutral: np.ndarray
    identity_basis: np.ndarray
    expression_basis: np.ndarray
    expression_names: tuple[str, ...]
    triangles: np.ndarray
    uv_coords: np.ndarray
    triangle_uvs: np.ndarray
    landmark_vertices: np.ndarray
    jawline_right: np.ndarray
    jawline_left: np.ndarray
    jawline_right_extended: np.ndarray
    jawline_left_extended: np.ndarray
    vertex_masks: dict[str, np.ndarray]
    symmetry: np.ndarray
    name: str = "ICT Face Model Light"
    source: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # -- sizes -------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return int(self.neutral.shape[0])

    @property
    def n_identity(self) -> int:
        return int(self.identity_basis.shape[0])

    @property
    def n_expression(self) -> int:
        return int(self.expression_basis.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def expression_index(self, name: str) -> int:
        """Index of an expression shape by its name (KeyError names the valid ones)."""
        try:
            return self.expression_names.index(name)
        except ValueError:
            raise KeyError(f"unknown expression {name!r}; the model has: {', '.join(self.expression_names)}") from None

    def expression_vector(self, weights: dict[str, float] | None) -> np.ndarray:
        """{name: weight} -> (K_exp,) float64, unnamed shapes 0."""
        out = np.zeros(self.n_expression)
        for k, v in (weights or {}).items():
            out[self.expression_index(k)] = float(v)
        return out

    # -- evaluation --------------------------------------------------------
    def vertices(
        self,
        identity: np.ndarray | None = None,
        expression: np.ndarray | None = None,
        indices: np.ndarray | None = None,
    ) -> np.ndarray:
        """Mesh vertices for the given weights -> (n,3) float32 cm.

        ``identity`` (K_id,) in std units, ``expression`` (K_exp,) in [0,1]; ``indices``
        selects a subset of vertices (default all N). Only non-zero weights are summed,
        so a sparse expression costs little.
        """
        idx = slice(None) if indices is None else np.asarray(indices)
        out = np.array(self.neutral[idx], dtype=np.float32, copy=True)
        for weights, basis in ((identity, self.identity_basis), (expression, self.expression_basis)):
            if weights is None:
                continue
            w = np.asarray(weights, dtype=np.float32).ravel()
            if w.shape[0] != basis.shape[0]:
                raise ValueError(f"expected {basis.shape[0]} weights, got {w.shape[0]}")
            nz = np.flatnonzero(w)
            if nz.size == 0:
                continue
            if indices is not None:
                out += np.tensordot(w[nz], basis[np.ix_(nz, idx)], axes=1)
            elif nz.size * 2 > w.size:  # dense weights: one pass over the basis, no copy of it
                out += np.tensordot(w, basis, axes=1)
            else:
                out += np.tensordot(w[nz], basis[nz], axes=1)
        return out

    def restrict(self, indices: np.ndarray) -> LinearBasis:
        """The model restricted to ``indices`` (n,) as float64 arrays, for fast repeated evaluation."""
        ids = np.asarray(indices, dtype=np.int64).ravel()
        return LinearBasis(
            vertex_ids=ids,
            neutral=self.neutral[ids].astype(np.float64),
            identity=self.identity_basis[:, ids].astype(np.float64),
            expression=self.expression_basis[:, ids].astype(np.float64),
        )

    def region(self, name: str) -> np.ndarray:
        """Vertex ids (sorted) of a named vertex mask."""
        try:
            return np.flatnonzero(self.vertex_masks[name])
        except KeyError:
            raise KeyError(f"unknown region {name!r}; the model has: {', '.join(sorted(self.vertex_masks))}") from None
