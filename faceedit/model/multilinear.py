"""A multilinear (Tucker / HOSVD) identity x expression face model.

This is the model of Hong et al. (Sensors 2020), after Vlasic et al. and the
FaceWarehouse bilinear model: a data tensor ``T`` of I people x E expressions x
N vertices x 3 coordinates is decomposed by a higher-order SVD and a face is

    V(w_id, w_exp) = mean + C x2 w_id x3 w_exp        (flattened: (3N,))

with the core tensor ``C`` (3N, r_id, r_exp), identity weights ``w_id`` (r_id,)
and expression weights ``w_exp`` (r_exp,).  Data sample (person i, expression e)
is reproduced by ``w_id = U_id[i]``, ``w_exp = U_exp[e]`` where ``U_id`` (I, r_id)
and ``U_exp`` (E, r_exp) are the leading left singular vectors of the identity
and expression unfoldings.  ``mean`` is zero unless the model was built with
``center=True`` (the paper's model is uncentred; a centred one puts the data's
average face at weights 0).

Units are those of the data (FaceEdit's model space is centimetres, see
docs/CONTRACTS.md).  Layout: ``core`` row ``3*v + c`` is coordinate c (x, y, z)
of vertex v, so ``core.reshape(N, 3, r_id, r_exp)[v]`` is the (3, r_id, r_exp)
block of one vertex and restricting to a vertex subset is a plain gather.

Evaluation mirrors :class:`faceedit.model.FaceModel`: ``vertices(identity,
expression, indices) -> (n,3) float32`` and ``restrict(indices)`` -> a small
float64 model (:class:`RestrictedMultilinear`) with ``vertices`` and analytic
``jacobians`` for the fitter.

The module also reads and writes datasets laid out like FaceWarehouse (one
folder per person, one OBJ per expression, shared topology).
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from faceedit.errors import ModelError
from faceedit.io.atomic import atomic_write
from faceedit.model.face_model import LinearBasis

FORMAT = "faceedit-multilinear"
FORMAT_VERSION = 1

# bytes of float64 data handled per vertex chunk when building / evaluating
_CHUNK_BYTES = 32 * 1024 * 1024


def _check_weights(weights, count: int, what: str) -> np.ndarray:
    """A weight vector as (count,) float64; ModelError for a wrong length or non-finite values."""
    try:
        w = np.asarray(weights, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} weights must be numbers ({exc})") from exc
    if w.shape[0] != count:
        raise ModelError(f"expected {count} {what} weights, got {w.shape[0]}")
    if not np.all(np.isfinite(w)):
        raise ModelError(f"{what} weights contain NaN or inf")
    return w


def _lookup(key, names: tuple[str, ...], count: int, what: str) -> int:
    """Index of a data sample given by index or name."""
    if isinstance(key, str):
        try:
            return names.index(key)
        except ValueError:
            raise ModelError(f"unknown {what} {key!r}; the model has: {', '.join(names) or '(no names)'}") from None
    if isinstance(key, (bool, np.bool_)) or not isinstance(key, (int, np.integer)):
        raise ModelError(f"{what} must be an index or a name, got {key!r}")
    if not -count <= int(key) < count:
        raise ModelError(f"{what} index {key} out of range for {count} {what}s")
    return int(key) % count


# =====================================================================================
# the restricted (per-fit) model
# =====================================================================================
@dataclass(frozen=True)
class RestrictedMultilinear:
    """The multilinear model on a vertex subset, float64, for repeated evaluation.

    ``vertex_ids`` (n,) int64 ids into the full model; ``core`` (n, 3, r_id, r_exp)
    float64 (cm per unit weight product); ``mean`` (n, 3) float64 cm (zeros for an
    uncentred model); ``default_identity`` (r_id,) / ``default_expression`` (r_exp,)
    are the weights used when a weight vector is None (the data's mean weights).
    """

    vertex_ids: np.ndarray
    core: np.ndarray
    mean: np.ndarray
    default_identity: np.ndarray
    default_expression: np.ndarray

    @property
    def n_identity(self) -> int:
        return int(self.core.shape[2])

    @property
    def n_expression(self) -> int:
        return int(self.core.shape[3])

    def _weights(self, identity, expression) -> tuple[np.ndarray, np.ndarray]:
        wi = self.default_identity if identity is None else _check_weights(identity, self.n_identity, "identity")
        we = self.default_expression if expression is None else _check_weights(expression, self.n_expression, "expression")
        return wi, we

    def vertices(self, identity: np.ndarray | None = None, expression: np.ndarray | None = None) -> np.ndarray:
        """Mesh at the subset -> (n,3) float64 cm: ``mean + C x2 identity x3 expression``."""
        wi, we = self._weights(identity, expression)
        return self.mean + (self.core @ we) @ wi

    def jacobians(
        self, identity: np.ndarray | None = None, expression: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Partial derivatives of ``vertices`` -> (J_id (n,3,r_id), J_exp (n,3,r_exp)) float64.

        The model is bilinear, so ``J_id = C x3 expression`` and ``J_exp = C x2 identity``
        are exact, and ``vertices = mean + J_id @ identity = mean + J_exp @ expression``.
        """
        wi, we = self._weights(identity, expression)
        return self.core @ we, wi @ self.core

    def fix_expression(self, expression: np.ndarray | None = None) -> LinearBasis:
        """The model with the expression held fixed: a LinearBasis linear in identity.

        ``neutral`` = mean, ``identity`` (r_id, n, 3) = J_id, ``expression`` empty (0, n, 3);
        its ``vertices(identity=w)`` equals ``self.vertices(w, expression)``.
        """
        j_id, _ = self.jacobians(None, expression)
        n = self.core.shape[0]
        return LinearBasis(
            vertex_ids=self.vertex_ids,
            neutral=self.mean.copy(),
            identity=np.ascontiguousarray(np.moveaxis(j_id, 2, 0)),
            expression=np.zeros((0, n, 3)),
        )

    def fix_identity(self, identity: np.ndarray | None = None) -> LinearBasis:
        """The model with the identity held fixed: a LinearBasis linear in expression.

        ``neutral`` = mean, ``identity`` empty (0, n, 3), ``expression`` (r_exp, n, 3) = J_exp.
        """
        _, j_exp = self.jacobians(identity, None)
        n = self.core.shape[0]
        return LinearBasis(
            vertex_ids=self.vertex_ids,
            neutral=self.mean.copy(),
            identity=np.zeros((0, n, 3)),
            expression=np.ascontiguousarray(np.moveaxis(j_exp, 2, 0)),
        )


# =====================================================================================
# the model
# =====================================================================================
@dataclass
class MultilinearModel:
    """A Tucker-decomposed identity x expression face model (see the module docstring).

    Attributes (N vertices, F triangles, I people and E expressions in the data):
      core (3N, r_id, r_exp) float32, row 3v+c = coordinate c of vertex v, cm;
      U_id (I, r_id), U_exp (E, r_exp) float64 orthonormal columns: row i / e are the
        weights of data person i / expression e;
      mean (N,3) float32 cm or None (uncentred model, the paper's);
      triangles (F,3) int32; person_names (I,), expression_names (E,) tuples of str;
      sv_id (I,), sv_exp (E,) float64: all singular values of the (centred if ``mean``)
        data's identity / expression unfoldings, descending (cm); sv_vert the vertex
        unfolding's when the vertex mode was truncated, else empty;
      relative_error: ||T - T_hat||_F / ||T - mean(T)||_F of the build data (the error
        relative to the data's variation about its average face); rms_error: the root
        mean square per-vertex distance error (cm); both measured at build on the stored core;
      landmark_vertices (68,) int64 or None; metadata: JSON-safe dict carried along.
    """

    core: np.ndarray
    U_id: np.ndarray
    U_exp: np.ndarray
    triangles: np.ndarray
    mean: np.ndarray | None = None
    person_names: tuple[str, ...] = ()
    expression_names: tuple[str, ...] = ()
    sv_id: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sv_exp: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sv_vert: np.ndarray = field(default_factory=lambda: np.zeros(0))
    relative_error: float = float("nan")
    rms_error: float = float("nan")
    landmark_vertices: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)
    name: str = "multilinear face model"

    def __post_init__(self) -> None:
        self.core = np.asarray(self.core)
        self.U_id = np.asarray(self.U_id, np.float64)
        self.U_exp = np.asarray(self.U_exp, np.float64)
        self.triangles = np.asarray(self.triangles, np.int32).reshape(-1, 3)
        self.person_names = tuple(str(s) for s in self.person_names)
        self.expression_names = tuple(str(s) for s in self.expression_names)
        self.sv_id = np.asarray(self.sv_id, np.float64).ravel()
        self.sv_exp = np.asarray(self.sv_exp, np.float64).ravel()
        self.sv_vert = np.asarray(self.sv_vert, np.float64).ravel()
        problems = []
        if self.core.ndim != 3 or self.core.shape[0] % 3 or self.core.shape[0] == 0:
            raise ModelError(f"multilinear core must be (3N, r_id, r_exp), got shape {self.core.shape}")
        _, r_id, r_exp = self.core.shape
        n = self.core.shape[0] // 3
        if self.U_id.ndim != 2 or self.U_id.shape[1] != r_id:
            problems.append(f"U_id {self.U_id.shape} does not have r_id={r_id} columns")
        if self.U_exp.ndim != 2 or self.U_exp.shape[1] != r_exp:
            problems.append(f"U_exp {self.U_exp.shape} does not have r_exp={r_exp} columns")
        if self.mean is not None:
            self.mean = np.asarray(self.mean, np.float32)
            if self.mean.shape != (n, 3):
                problems.append(f"mean {self.mean.shape} is not ({n}, 3)")
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= n):
            problems.append("triangle vertex ids out of range")
        if self.person_names and len(self.person_names) != self.U_id.shape[0]:
            problems.append(f"{len(self.person_names)} person names for {self.U_id.shape[0]} people")
        if self.expression_names and len(self.expression_names) != self.U_exp.shape[0]:
            problems.append(f"{len(self.expression_names)} expression names for {self.U_exp.shape[0]} expressions")
        if self.landmark_vertices is not None:
            self.landmark_vertices = np.asarray(self.landmark_vertices, np.int64).ravel()
            if self.landmark_vertices.size and (self.landmark_vertices.min() < 0 or self.landmark_vertices.max() >= n):
                problems.append("landmark vertex ids out of range")
        if problems:
            raise ModelError("inconsistent multilinear model: " + "; ".join(problems))

    # -- sizes ---------------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return int(self.core.shape[0] // 3)

    @property
    def n_identity(self) -> int:
        """r_id, the number of identity weights."""
        return int(self.core.shape[1])

    @property
    def n_expression(self) -> int:
        """r_exp, the number of expression weights."""
        return int(self.core.shape[2])

    @property
    def ranks(self) -> tuple[int, int]:
        return self.n_identity, self.n_expression

    @property
    def core4(self) -> np.ndarray:
        """The core viewed as (N, 3, r_id, r_exp) (no copy)."""
        return self.core.reshape(self.n_vertices, 3, self.n_identity, self.n_expression)

    @property
    def mean_identity(self) -> np.ndarray:
        """(r_id,) the average of the data's identity weights (used when identity is None)."""
        return self.U_id.mean(axis=0)

    @property
    def mean_expression(self) -> np.ndarray:
        """(r_exp,) the average of the data's expression weights (used when expression is None).

        By bilinearity, ``vertices(None, None)`` is the average of the model's
        reconstructions of all I*E data samples.
        """
        return self.U_exp.mean(axis=0)

    # -- data samples ----------------------------------------------------------------
    def weights_of(self, person: int | str, expression: int | str) -> tuple[np.ndarray, np.ndarray]:
        """Weights reproducing data sample (person, expression) -> ((r_id,), (r_exp,)) float64.

        ``person`` / ``expression`` are indices or names.  At full rank the sample is
        reproduced exactly; truncated, this is its HOSVD projection.
        """
        i = _lookup(person, self.person_names, self.U_id.shape[0], "person")
        e = _lookup(expression, self.expression_names, self.U_exp.shape[0], "expression")
        return self.U_id[i].copy(), self.U_exp[e].copy()

    # -- evaluation ------------------------------------------------------------------
    def vertices(
        self,
        identity: np.ndarray | None = None,
        expression: np.ndarray | None = None,
        indices: np.ndarray | None = None,
    ) -> np.ndarray:
        """Mesh vertices for the given weights -> (n,3) float32 cm.

        ``identity`` (r_id,), ``expression`` (r_exp,); None means the data's mean
        weights.  ``indices`` selects vertices (int ids or an (N,) bool mask; default
        all).  Computed in float64 over vertex chunks.  For many evaluations on one
        subset use :meth:`restrict`.
        """
        wi = self.mean_identity if identity is None else _check_weights(identity, self.n_identity, "identity")
        we = self.mean_expression if expression is None else _check_weights(expression, self.n_expression, "expression")
        ids = None if indices is None else self._check_indices(indices)
        core4 = self.core4
        n = self.n_vertices if ids is None else ids.size
        out = np.empty((n, 3), np.float32)
        step = max(1, _CHUNK_BYTES // (24 * self.n_identity * self.n_expression))
        for a in range(0, n, step):
            sl = slice(a, min(a + step, n))
            block = core4[sl] if ids is None else core4[ids[sl]]
            v = (block.astype(np.float64) @ we) @ wi
            if self.mean is not None:
                v += self.mean[sl] if ids is None else self.mean[ids[sl]]
            out[sl] = v
        return out

    def restrict(self, indices: np.ndarray) -> RestrictedMultilinear:
        """The model on vertices ``indices`` (n,) as float64, for fast repeated evaluation."""
        ids = self._check_indices(indices)
        mean = np.zeros((ids.size, 3)) if self.mean is None else self.mean[ids].astype(np.float64)
        return RestrictedMultilinear(
            vertex_ids=ids,
            core=self.core4[ids].astype(np.float64),
            mean=mean,
            default_identity=self.mean_identity,
            default_expression=self.mean_expression,
        )

    def jacobians(
        self,
        identity: np.ndarray | None = None,
        expression: np.ndarray | None = None,
        indices: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """d vertices / d identity (n,3,r_id) and d vertices / d expression (n,3,r_exp), float64.

        ``indices`` default all vertices (memory n*3*(r_id+r_exp)*8 bytes).  Repeated
        callers should keep ``restrict(indices)`` and call its ``jacobians``.
        """
        ids = np.arange(self.n_vertices) if indices is None else indices
        return self.restrict(ids).jacobians(identity, expression)

    def _check_indices(self, indices) -> np.ndarray:
        idx = np.asarray(indices)
        if idx.dtype == bool:
            if idx.shape != (self.n_vertices,):
                raise ModelError(f"a vertex mask must have shape ({self.n_vertices},), got {idx.shape}")
            return np.flatnonzero(idx)
        if idx.size == 0:
            return np.zeros(0, np.int64)
        if not np.issubdtype(idx.dtype, np.integer):
            raise ModelError(f"vertex indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64).ravel()
        if idx.min() < 0 or idx.max() >= self.n_vertices:
            raise ModelError(f"vertex indices must lie in [0, {self.n_vertices}), got [{idx.min()}, {idx.max()}]")
        return idx

    # -- storage ---------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (.npz, uncompressed) atomically (temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "name": self.name,
            "person_names": list(self.person_names),
            "expression_names": list(self.expression_names),
            "relative_error": float(self.relative_error),
            "rms_error": float(self.rms_error),
            "has_mean": self.mean is not None,
            "has_landmarks": self.landmark_vertices is not None,
            "metadata": self.metadata,
        }
        try:
            meta_bytes = json.dumps(meta, allow_nan=True).encode()
        except (TypeError, ValueError) as exc:
            raise ModelError(f"model metadata must be JSON-safe to save it ({exc})") from exc
        arrays = {
            "core": self.core,
            "U_id": self.U_id,
            "U_exp": self.U_exp,
            "triangles": self.triangles,
            "sv_id": self.sv_id,
            "sv_exp": self.sv_exp,
            "sv_vert": self.sv_vert,
            "meta": np.frombuffer(meta_bytes, np.uint8),
        }
        if self.mean is not None:
            arrays["mean"] = self.mean
        if self.landmark_vertices is not None:
            arrays["landmark_vertices"] = self.landmark_vertices
        with atomic_write(path, "wb") as f:
            np.savez(f, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "MultilinearModel":
        """Read a model written by :meth:`save`; ModelError when missing, foreign or damaged."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"no multilinear model file at {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                    raise ModelError(f"{path} is not a FaceEdit multilinear model file")
                if meta.get("version") != FORMAT_VERSION:
                    raise ModelError(
                        f"{path} is a multilinear model of format version {meta.get('version')}; "
                        f"this FaceEdit reads version {FORMAT_VERSION}: build it again"
                    )
                arrays = {k: z[k] for k in ("core", "U_id", "U_exp", "triangles", "sv_id", "sv_exp", "sv_vert")}
                mean = z["mean"] if meta["has_mean"] else None
                landmarks = z["landmark_vertices"] if meta["has_landmarks"] else None
        except ModelError:
            raise
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ModelError(f"the multilinear model file {path} is damaged ({exc})") from exc
        try:
            return cls(
                mean=mean,
                landmark_vertices=landmarks,
                person_names=tuple(meta["person_names"]),
                expression_names=tuple(meta["expression_names"]),
                relative_error=float(meta["relative_error"]),
                rms_error=float(meta["rms_error"]),
                metadata=dict(meta["metadata"]),
                name=str(meta["name"]),
                **arrays,
            )
        except ModelError as exc:
            raise ModelError(f"the multilinear model file {path} is inconsistent ({exc})") from exc
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"the multilinear model file {path} is damaged ({exc})") from exc


def load_multilinear(path: str | Path) -> MultilinearModel:
    """Read a saved multilinear model (.npz) -> MultilinearModel (see MultilinearModel.load)."""
    return MultilinearModel.load(path)


# =====================================================================================
# building: HOSVD
# =====================================================================================
def _check_tensor(tensor) -> np.ndarray:
    t = np.asarray(tensor)
    if t.ndim != 4 or t.shape[3] != 3:
        raise ModelError(f"the data tensor must be (people, expressions, vertices, 3), got shape {t.shape}")
    if min(t.shape) == 0:
        raise ModelError(f"the data tensor is empty (shape {t.shape})")
    if not np.issubdtype(t.dtype, np.floating) and not np.issubdtype(t.dtype, np.integer):
        raise ModelError(f"the data tensor must be numeric, got dtype {t.dtype}")
    return t


def _chunks(n_vertices: int, bytes_per_vertex: int):
    step = max(1, _CHUNK_BYTES // max(1, bytes_per_vertex))
    for a in range(0, n_vertices, step):
        yield slice(a, min(a + step, n_vertices))


def _leading(gram: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition of a symmetric Gram matrix -> (singular values desc, vectors).

    Each vector's sign is fixed so its largest-magnitude entry is positive (deterministic).
    """
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1]
    evals, evecs = evals[order], evecs[:, order]
    pivot = np.argmax(np.abs(evecs), axis=0)
    signs = np.sign(evecs[pivot, np.arange(evecs.shape[1])])
    signs[signs == 0] = 1.0
    return np.sqrt(np.clip(evals, 0.0, None)), evecs * signs


def _reconstruct(core4: np.ndarray, u_id: np.ndarray, u_exp: np.ndarray) -> np.ndarray:
    """Core block (n, 3, r_id, r_exp) -> the data samples it models (I, E, n, 3), float64."""
    x = np.tensordot(core4.astype(np.float64), u_exp, axes=(3, 1))  # (n, 3, r_id, E)
    y = np.tensordot(x, u_id, axes=(2, 1))  # (n, 3, E, I)
    return y.transpose(3, 2, 0, 1)


def _gram_pass(t: np.ndarray, mean: np.ndarray | None, sample_gram: bool):
    """One pass over vertex chunks of the (centred) data D -> (G_id, G_exp, K or None, ||D||^2)."""
    n_id, n_exp, n_vert, _ = t.shape
    g_id = np.zeros((n_id, n_id))
    g_exp = np.zeros((n_exp, n_exp))
    k = np.zeros((n_id * n_exp, n_id * n_exp)) if sample_gram else None
    total = 0.0
    for sl in _chunks(n_vert, 24 * n_id * n_exp):
        d = t[:, :, sl].astype(np.float64)
        if mean is not None:
            d -= mean[sl]
        g_id += np.tensordot(d, d, axes=([1, 2, 3], [1, 2, 3]))
        g_exp += np.tensordot(d, d, axes=([0, 2, 3], [0, 2, 3]))
        if k is not None:
            flat = d.reshape(n_id * n_exp, -1)
            k += flat @ flat.T
        total += float(np.vdot(d, d))
    return g_id, g_exp, k, total


def hosvd_spectra(tensor: np.ndarray, center: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Singular values of the identity and expression unfoldings -> ((I,), (E,)) float64, descending.

    ``tensor`` (I, E, N, 3); with ``center`` the data's mean face is removed first.
    Use them (e.g. with :func:`rank_for_energy`) to choose ranks before building.
    """
    t = _check_tensor(tensor)
    mean = t.mean(axis=(0, 1), dtype=np.float64) if center else None
    g_id, g_exp, _, _ = _gram_pass(t, mean, False)
    return _leading(g_id)[0], _leading(g_exp)[0]


def rank_for_energy(singular_values: np.ndarray, keep: float) -> int:
    """Smallest rank r whose leading singular values hold at least ``keep`` (0<keep<=1) of
    the squared-singular-value energy of their mode."""
    s2 = np.asarray(singular_values, np.float64) ** 2
    if not 0.0 < keep <= 1.0:
        raise ModelError(f"keep must be a fraction in (0, 1], got {keep}")
    if s2.size == 0 or s2.sum() == 0:
        return 1
    frac = np.cumsum(s2) / s2.sum()
    return int(min(np.searchsorted(frac, keep - 1e-12) + 1, s2.size))


def truncation_bounds(
    sv_id: np.ndarray,
    sv_exp: np.ndarray,
    r_id: int,
    r_exp: int,
    sv_vert: np.ndarray | None = None,
    r_vert: int | None = None,
) -> tuple[float, float]:
    """Bounds on the Frobenius reconstruction error of a truncated HOSVD -> (lower, upper), data units.

    With the tail energies t_n = sum of squared discarded singular values of mode n,
    ``sqrt(max_n t_n) <= ||D - D_hat|| <= sqrt(sum_n t_n)``.  The lower bound holds for
    any approximation of those multilinear ranks (Eckart-Young on each unfolding), so
    the truncated HOSVD is within a factor sqrt(#truncated modes) of the optimum.
    """
    tails = [float(np.sum(np.asarray(sv_id)[r_id:] ** 2)), float(np.sum(np.asarray(sv_exp)[r_exp:] ** 2))]
    if sv_vert is not None and r_vert is not None:
        tails.append(float(np.sum(np.asarray(sv_vert)[r_vert:] ** 2)))
    return float(np.sqrt(max(tails))), float(np.sqrt(sum(tails)))


def _check_rank(r, limit: int, what: str) -> int:
    if isinstance(r, (bool, np.bool_)) or not isinstance(r, (int, np.integer)):
        raise ModelError(f"{what} must be an integer, got {r!r}")
    if not 1 <= int(r) <= limit:
        raise ModelError(f"{what} must be between 1 and {limit}, got {r}")
    return int(r)


def build_multilinear(
    tensor: np.ndarray,
    r_id: int,
    r_exp: int,
    *,
    r_vert: int | None = None,
    center: bool = False,
    triangles: np.ndarray | None = None,
    person_names: Sequence[str] = (),
    expression_names: Sequence[str] = (),
    landmark_vertices: np.ndarray | None = None,
    metadata: dict | None = None,
    name: str = "multilinear face model",
    dtype=np.float32,
) -> MultilinearModel:
    """HOSVD of a data tensor (I people, E expressions, N vertices, 3) -> MultilinearModel.

    Method (Tucker / truncated higher-order SVD, De Lathauwer et al. 2000): with D the
    data (minus its mean face when ``center``), ``U_id`` are the leading ``r_id`` left
    singular vectors of the identity unfolding D_(id) (I x E*3N), ``U_exp`` the leading
    ``r_exp`` of the expression unfolding (E x I*3N), obtained from the eigenvectors of
    the small Gram matrices D_(n) D_(n)^T accumulated over vertex chunks (memory stays
    bounded for FaceWarehouse-size data).  The core is ``C = D x2 U_id^T x3 U_exp^T``
    (3N, r_id, r_exp), computed in float64 and stored as ``dtype``.  The vertex mode is
    not truncated by default (the "reduced core" of FaceWarehouse); with ``r_vert`` the
    core's vertex mode is also projected onto the ``r_vert`` leading left singular
    vectors of the vertex unfolding (3N x I*E) - this smooths/compresses the shape
    space but the stored core keeps its (3N, r_id, r_exp) size.  Costs about
    3N*(I^2*E + E^2*I) flops, plus 3N*(I*E)^2 with ``r_vert``.

    Choosing the truncation: the ranks are the caller's.  ``r_id = I, r_exp = E``
    reproduces every sample exactly (to float rounding of the stored core).  The model's
    ``sv_id`` / ``sv_exp`` (or :func:`hosvd_spectra` before building) are the mode
    spectra: dropping singular values whose squares sum to t_id and t_exp costs a
    Frobenius error between sqrt(max(t_id, t_exp)) and sqrt(t_id + t_exp)
    (:func:`truncation_bounds`; exactly sqrt(t) when only one mode is truncated), and
    the truncated HOSVD is within sqrt(2) of the best model of those ranks.  Pick the
    ranks from that, e.g. ``rank_for_energy(sv, 0.99)`` per mode; FaceWarehouse used
    (50, 25) of (150, 47).  The achieved error is reported as ``relative_error``
    (relative to the data's variation about its mean face) and ``rms_error`` (cm).

    ``triangles`` (F,3), names, ``landmark_vertices`` and ``metadata`` are carried into
    the model.  Raises ModelError for a malformed tensor, non-finite data or bad ranks.
    """
    t = _check_tensor(tensor)
    n_id, n_exp, n_vert, _ = t.shape
    r_id = _check_rank(r_id, n_id, "r_id")
    r_exp = _check_rank(r_exp, n_exp, "r_exp")
    if r_vert is not None:
        r_vert = _check_rank(r_vert, min(3 * n_vert, n_id * n_exp), "r_vert")
    mean = t.mean(axis=(0, 1), dtype=np.float64)
    if not np.all(np.isfinite(mean)):
        raise ModelError("the data tensor contains non-finite values (NaN or inf)")
    tri = np.zeros((0, 3), np.int32) if triangles is None else np.asarray(triangles)
    if np.dtype(dtype).kind != "f":
        raise ModelError(f"the core dtype must be a floating-point type, got {dtype!r}")
    # centre on the mean as it will be stored, so the error below is the stored model's
    used_mean = mean.astype(np.float32).astype(np.float64) if center else None

    g_id, g_exp, k, total = _gram_pass(t, used_mean, r_vert is not None)
    sv_id, u_id_full = _leading(g_id)
    sv_exp, u_exp_full = _leading(g_exp)
    u_id, u_exp = u_id_full[:, :r_id], u_exp_full[:, :r_exp]
    # variation of the data about its mean face, for the relative error
    variation = total if center else total - n_id * n_exp * float(np.sum(mean * mean))

    core = np.empty((n_vert, 3, r_id, r_exp), dtype) if r_vert is None else None
    sv_vert = np.zeros(0)
    u_v = None
    if r_vert is not None:
        sv_all, vecs = _leading(k)
        sv_vert = sv_all
        keep = [j for j in range(r_vert) if sv_all[j] > 1e-12 * max(sv_all[0], 1e-300)]
        vecs, sv_keep = vecs[:, keep], sv_all[keep]
        u_v = np.empty((n_vert, 3, len(keep)))
        m = np.zeros((len(keep), r_id * r_exp))
    for sl in _chunks(n_vert, 24 * n_id * n_exp):
        d = t[:, :, sl].astype(np.float64)
        if used_mean is not None:
            d -= used_mean[sl]
        a = np.tensordot(u_id.T, d, axes=(1, 0))  # (r_id, E, n, 3)
        b = np.tensordot(a, u_exp, axes=(1, 0))  # (r_id, n, 3, r_exp)
        block = np.ascontiguousarray(b.transpose(1, 2, 0, 3))  # (n, 3, r_id, r_exp)
        if u_v is not None:
            uv = (d.reshape(n_id * n_exp, -1).T @ vecs) / sv_keep  # (3n, k)
            u_v[sl] = uv.reshape(-1, 3, len(keep))
            m += uv.T @ block.reshape(-1, r_id * r_exp)
        else:
            core[sl] = block
    if u_v is not None:
        flat_uv = u_v.reshape(-1, len(keep))
        projected = (flat_uv @ m).reshape(n_vert, 3, r_id, r_exp)
        core = projected.astype(dtype)
    core = core.astype(dtype, copy=False)
    # the achieved error, measured directly on the stored (dtype-rounded) core
    err2 = 0.0
    for sl in _chunks(n_vert, 24 * n_id * n_exp):
        d = t[:, :, sl].astype(np.float64)
        if used_mean is not None:
            d -= used_mean[sl]
        d -= _reconstruct(core[sl], u_id, u_exp)
        err2 += float(np.vdot(d, d))
    rel = float(np.sqrt(err2 / variation)) if variation > 0 else 0.0
    rms = float(np.sqrt(err2 / (n_id * n_exp * n_vert)))
    return MultilinearModel(
        core=core.reshape(3 * n_vert, r_id, r_exp),
        U_id=u_id,
        U_exp=u_exp,
        triangles=tri,
        mean=used_mean,
        person_names=tuple(person_names),
        expression_names=tuple(expression_names),
        sv_id=sv_id,
        sv_exp=sv_exp,
        sv_vert=sv_vert,
        relative_error=rel,
        rms_error=rms,
        landmark_vertices=landmark_vertices,
        metadata=dict(metadata or {}),
        name=name,
    )


# =====================================================================================
# FaceWarehouse-like datasets
# =====================================================================================
def _natural_key(s: str):
    return [int(p) if p.isdigit() else p.casefold() for p in re.split(r"(\d+)", s)]


def read_obj_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of one OBJ -> (vertices (N,3) float64, triangles (F,3) int64).

    Reads ``v x y z [w | r g b]`` and ``f`` lines (``i``, ``i/t``, ``i//n``, ``i/t/n``
    corners, negative = relative ids); polygons are fan-triangulated.  Other lines
    (vt, vn, g, usemtl, comments) are ignored.  ModelError names the file on any problem.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError(f"cannot read {path} ({exc})") from exc
    vlines: list[bytes] = []
    flines: list[bytes] = []
    for line in data.splitlines():
        if line.startswith(b"v ") or line.startswith(b"v\t"):
            vlines.append(line[2:])
        elif line.startswith(b"f ") or line.startswith(b"f\t"):
            flines.append(line[2:])
    if not vlines:
        raise ModelError(f"{path} has no vertices ('v' lines)")
    try:
        values = np.array(b" ".join(vlines).split(), dtype=np.float64)
        if values.size == 3 * len(vlines):
            verts = values.reshape(-1, 3)
        else:  # homogeneous w or per-vertex colours: keep x y z of each line
            verts = np.array([ln.split()[:3] for ln in vlines], dtype=np.float64)
            if verts.ndim != 2 or verts.shape[1] != 3:
                raise ValueError("a vertex line has fewer than 3 coordinates")
    except ValueError as exc:
        raise ModelError(f"{path}: malformed vertex line ({exc})") from exc
    if not np.all(np.isfinite(verts)):
        raise ModelError(f"{path}: non-finite vertex coordinates")
    n = verts.shape[0]
    try:
        joined = b" ".join(flines)
        tokens = joined.split()
        if b"/" not in joined and all(len(ln.split()) == 3 for ln in flines):
            tris = np.array(tokens, dtype=np.int64).reshape(-1, 3)
        else:
            out: list[list[int]] = []
            for ln in flines:
                ids = [int(c.split(b"/", 1)[0]) for c in ln.split()]
                if len(ids) < 3:
                    raise ValueError(f"a face with {len(ids)} corners")
                out.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
            tris = np.array(out, dtype=np.int64).reshape(-1, 3)
    except ValueError as exc:
        raise ModelError(f"{path}: malformed face line ({exc})") from exc
    tris = np.where(tris < 0, tris + n, tris - 1)  # OBJ ids are 1-based; negatives count back
    if tris.size and (tris.min() < 0 or tris.max() >= n):
        raise ModelError(f"{path}: a face refers to a vertex outside 1..{n}")
    return verts, tris


def _person_dirs(root: Path) -> list[Path]:
    return sorted(
        (p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
        key=lambda p: _natural_key(p.name),
    )


def _obj_files(folder: Path) -> dict[str, Path]:
    return {p.stem: p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".obj" and not p.name.startswith(".")}


def read_facewarehouse_like(
    root: str | Path, subdir: str | None = None, dtype=np.float32
) -> tuple[np.ndarray, list[str], list[str], np.ndarray]:
    """Read a dataset laid out like FaceWarehouse -> (tensor (I,E,N,3), person_names,
    expression_names, triangles (F,3) int32).

    Layout: ``root/<person>/[<subdir>/]<expression>.obj`` - one folder per person (hidden
    folders and loose files in ``root`` are ignored), one OBJ per expression, the same
    expression file names (case-sensitive stems, ``.obj`` in any case) for every person,
    and one shared topology (same vertex count and faces in every file).  People and
    expressions are ordered by natural sort of their names (pose_2 before pose_10).
    ``dtype`` is the tensor's (float32 keeps FaceWarehouse-size data in memory).

    Raises ModelError - naming the offending folder or file - when root is missing or
    holds no person folder, a person has no OBJ, an expression file is missing or extra,
    or a file's vertex count or faces differ from the first file's.
    """
    root = Path(root)
    if not root.is_dir():
        raise ModelError(f"dataset folder {root} does not exist or is not a folder")
    people = _person_dirs(root)
    if not people:
        raise ModelError(f"dataset folder {root} holds no person folders (expected {root}/<person>/<expression>.obj)")
    folders = []
    for p in people:
        folder = p / subdir if subdir else p
        if not folder.is_dir():
            raise ModelError(f"person folder {p} has no {subdir!r} subfolder")
        files = _obj_files(folder)
        if not files:
            raise ModelError(f"person folder {folder} holds no .obj files")
        folders.append((folder, files))
    ref_folder, ref_files = folders[0]
    expressions = sorted(ref_files, key=_natural_key)
    for folder, files in folders[1:]:
        missing = [e for e in expressions if e not in files]
        if missing:
            raise ModelError(
                f"{folder / (missing[0] + '.obj')} is missing: every person needs the expressions of "
                f"{ref_folder} ({len(missing)} missing in {folder})"
            )
        extra = sorted(set(files) - set(expressions), key=_natural_key)
        if extra:
            raise ModelError(f"{files[extra[0]]} has no counterpart in {ref_folder}: every person needs the same expressions")
    first = ref_files[expressions[0]]
    verts0, tris0 = read_obj_mesh(first)
    n = verts0.shape[0]
    tensor = np.empty((len(folders), len(expressions), n, 3), dtype)
    for i, (_folder, files) in enumerate(folders):
        for e, name in enumerate(expressions):
            f = files[name]
            verts, tris = (verts0, tris0) if (i, e) == (0, 0) else read_obj_mesh(f)
            if verts.shape[0] != n:
                raise ModelError(f"{f} has {verts.shape[0]} vertices but {first} has {n}: all meshes must share one topology")
            if tris.shape != tris0.shape or not np.array_equal(tris, tris0):
                raise ModelError(f"{f} has different faces from {first}: all meshes must share one topology")
            tensor[i, e] = verts
    return tensor, [p.name for p in people], expressions, tris0.astype(np.int32)


def _check_names(names: Sequence[str], count: int, what: str) -> list[str]:
    names = [str(s) for s in names]
    if len(names) != count:
        raise ModelError(f"{len(names)} {what} names for {count} {what}s")
    bad = [s for s in names if not s or s.startswith(".") or any(c in s for c in '/\\:*?"<>|\0') or s != s.strip()]
    if bad:
        raise ModelError(f"{what} name {bad[0]!r} cannot be used as a file name")
    if len({s.casefold() for s in names}) != len(names):
        raise ModelError(f"{what} names must be unique (ignoring case): {names}")
    return names


def write_obj_mesh(path: str | Path, vertices: np.ndarray, triangles: np.ndarray) -> Path:
    """Write one OBJ (``v`` lines with 9 significant digits - exact for float32 - and 1-based
    ``f`` lines) atomically (temporary file, then rename)."""
    path = Path(path)
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(triangles, np.int64).reshape(-1, 3) + 1
    text = ("v %.9g %.9g %.9g\n" * v.shape[0]) % tuple(v.ravel()) + ("f %d %d %d\n" * f.shape[0]) % tuple(f.ravel())
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="ascii", newline="\n") as out:
            out.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_facewarehouse_like(
    root: str | Path,
    tensor: np.ndarray,
    triangles: np.ndarray,
    person_names: Sequence[str] | None = None,
    expression_names: Sequence[str] | None = None,
    subdir: str | None = None,
) -> Path:
    """Lay out meshes as a FaceWarehouse-like dataset -> root.

    ``tensor`` (I, E, N, 3) vertex positions, ``triangles`` (F, 3) 0-based vertex ids;
    writes ``root/<person>/[<subdir>/]<expression>.obj`` (default names person_000...,
    expr_0...).  :func:`read_facewarehouse_like` reads people and expressions back in
    natural-sort order of their names, so choose names that sort as intended.  Existing
    files of the same names are replaced; other files are left alone.
    """
    t = _check_tensor(tensor)
    n_id, n_exp, n_vert, _ = t.shape
    tri = np.asarray(triangles)
    if tri.size and (tri.ndim != 2 or tri.shape[1] != 3 or tri.min() < 0 or tri.max() >= n_vert):
        raise ModelError(f"triangles must be (F, 3) vertex ids in [0, {n_vert})")
    if person_names is None:
        person_names = [f"person_{i:03d}" for i in range(n_id)]
    if expression_names is None:
        expression_names = [f"expr_{e}" for e in range(n_exp)]
    people = _check_names(person_names, n_id, "person")
    exprs = _check_names(expression_names, n_exp, "expression")
    root = Path(root)
    for i, person in enumerate(people):
        folder = root / person / subdir if subdir else root / person
        folder.mkdir(parents=True, exist_ok=True)
        for e, expr in enumerate(exprs):
            write_obj_mesh(folder / f"{expr}.obj", t[i, e], tri)
    return root


__all__ = [
    "MultilinearModel",
    "RestrictedMultilinear",
    "build_multilinear",
    "hosvd_spectra",
    "load_multilinear",
    "rank_for_energy",
    "read_facewarehouse_like",
    "read_obj_mesh",
    "truncation_bounds",
    "write_facewarehouse_like",
    "write_obj_mesh",
]
