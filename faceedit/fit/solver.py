"""``fit_face``: L-BFGS-B on the energy of :mod:`faceedit.fit.energy`, and the contour rounds.

Methods:
- ``fixed``: the 68 ICT landmark vertices (``model.landmark_vertices``), never updated;
- ``candidates``: eos-style, iBUG 0-7 / 9-16 take the jawline candidate (ICT extended lists,
  subject's right / left) whose projection is nearest to the target, refit, repeat;
- ``adaptive``: Algorithm 1 of Hong et al. 2020 (hull, normals, contact points, visibility,
  nearest visible vertex; see :mod:`faceedit.fit.contour`), refit, repeat.

``rounds[0]`` is the initial fit with the ICT landmark vertices (or a warm start's
correspondences). Rounds 1.. update the contour correspondences with the method and refit; they
repeat until the energy stops decreasing (relative decrease < ``FitOptions.energy_tol``), the
correspondences stop changing, or ``FitOptions.max_rounds``. The best of rounds 1.. is returned
(so a result always carries its method's correspondences; a warm start of the same method may
also keep its own).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields, replace
from typing import Callable

import numpy as np
from scipy.linalg.lapack import dtrtri as _dtrtri
from scipy.optimize import Bounds, minimize

from faceedit.errors import Cancelled, FitError
from faceedit.fit import contour as C
from faceedit.fit._blas import single_threaded_blas
from faceedit.fit.camera import Pose, initial_pose, project
from faceedit.fit.energy import N_POSE, LandmarkEnergy, Priors, ShapeRows, face_size
from faceedit.fit.result import METHODS, ContourRound, FitResult

N_LANDMARKS = 68
INNER = np.arange(17, 68)
CONTOUR = np.arange(0, 17)


# Eye-gaze shapes: 68 landmarks have no pupil points, so the fit cannot observe gaze; left free,
# the eyeLook* shapes were used to bend the eyelid landmarks (eyeLookUp_L at 0.8-1.0 on frontal
# photos) and showed up as staring eyes in the editor.
GAZE_SHAPES = tuple(f"eyeLook{d}_{s}" for d in ("Down", "In", "Out", "Up") for s in ("L", "R"))


def expression_upper_bounds(names, options: "FitOptions") -> np.ndarray:
    """Upper bound of each expression weight (K_exp,): 1, or 0 for ``options.unfitted_expressions``."""
    excluded = set(options.unfitted_expressions)
    return np.array([0.0 if n in excluded else 1.0 for n in names])


@dataclass(frozen=True)
class FitOptions:
    """Parameters of :func:`fit_face` (all have working defaults; the energy is normalized by the
    face size, so they do not depend on the image resolution).

    identity_prior: lambda_id, weight of the ridge ||w_id||^2 (identity in std units). 2e-3
        recovers pose and scale on synthetic faces; 5e-4 (the MAP value for the ~2%-of-face-size
        annotation noise) fits HELEN landmarks closer (contour error 0.0135 vs 0.0158) but lets
        identity trade with scale (synthetic scale errors up to 70%).
    expression_prior: lambda_exp, weight of the L1 term sum(w_exp) (w_exp in [0, 1]). 1.5e-2 keeps
        the expression sparser: at 1e-3 the four fixture photos got 8-22 shapes above 0.15, many at
        the bound 1 and contradictory (jawLeft and jawRight both > 0.6 on a neutral face); at 1.5e-2
        3-11, at 3e-2 1-7. 3e-2 already costs the synthetic test's yaw recovery its 3 degree bound
        (3.04), so 1.5e-2. The contour error barely moves (HELEN, detected landmarks, tune_fit.py,
        overall: 1e-3 0.0423, 1e-2 0.0425, 1.5e-2 0.0426, 3e-2 0.0427, 1e-1 0.0428).
    contour_weight: weight c_k of the 17 contour landmarks in the data term (inner ones: 1). 4.0 was
        chosen with benchmarks/tune_fit.py on HELEN test with dlib-detected landmarks (the eval
        protocol), tuned on the even-indexed images, checked on the odd ones: contour error per
        |yaw| bin 0-15/15-30/30-45 (bins of a default fit), all 330 images: weight 1 0.0415 /
        0.0484 / 0.0546 (mean 0.0438), 3: 0.0404 / 0.0470 / 0.0530 (0.0427), 4: 0.0402 / 0.0468 /
        0.0522 (0.0424), 6: 0.0400 / 0.0465 / 0.0522 (0.0422); held-out odd half 0.0441 -> 0.0426
        at 4. The fit follows the detected contour more closely (mean fit-to-detection contour
        distance 0.014 -> ~0.008 outer-eye distances); lowering the weight, so the shape prior
        smooths the detection, was worse at every weight tried (0.5: 0.0452, 0.25: 0.0472), and
        weights above 4 move fitted yaws toward 0 (fewer faces in the 30-45 bin) for < 0.0003.
        It also lowers the fixed and candidates methods' contour errors (0.0494 -> 0.0451,
        0.0504 -> 0.0473). With initial_contour_weight and contour_weight_yaw below (the defaults),
        all 330: 0.0402 / 0.0466 / 0.0519 (mean 0.0423); held-out odd half 0.0396 / 0.0475 /
        0.0541 (0.0425) vs 0.0411 / 0.0491 / 0.0566 (0.0441) at weight 1. Still 2-6% above the
        detector itself (0.0391 / 0.0450 / 0.0492): its error is mostly along the contour
        (tangential 0.033, normal 0.017), which the fit follows; a robust (Huber) contour loss,
        other identity/expression priors, more rounds or iterations, more candidate rings and
        other vertex choices (nearest to the landmark-contact segment, ignoring visibility)
        changed the mean by < 0.0005 or made it worse.
    initial_contour_weight: the contour weight of round 0 of an adaptive or candidates fit when
        it uses the ICT landmark vertices (a cold start, or a warm start from another method):
        those fixed jaw vertices are the wrong correspondences away from frontal, and pulling
        them hard toward the silhouette landmarks bends pose and shape (with 4.0 one synthetic
        yaw-60 face came out 4.8 degrees and 114% in scale off, see
        tests/test_fit_solver.py). Its energy is then re-evaluated with ``contour_weight``, so
        every recorded round energy is the same function. The fixed method uses contour_weight.
    contour_weight_yaw: (full, one) |yaw| degrees: an adaptive/candidates fit whose round-0 yaw
        (a warm start's: the init's) is above ``full`` uses a contour weight tapered linearly to
        1.0 at ``one`` and beyond, fixed for all its rounds. On the 18 synthetic faces of
        tests/test_fit_solver.py (yaw up to 60, 300-W style silhouette contour) a weight of 4 at
        every yaw costs up to 3.2 degrees of yaw and 27% of scale (weight 1: 2.55 degrees, 9%):
        at |yaw| >= 40 the far-side contour points crowd on the silhouette, which the vertex
        correspondences hit only roughly, and a strong pull on them bends pose and scale. Tapers
        (30, 45) still gave 4.6 degrees (a yaw-45 face whose round-0 yaw is ~38); (30, 40),
        (25, 40), (20, 35) give 2.55 degrees / 9%. On HELEN (detected landmarks, 13 of 330 faces
        beyond 30 degrees) (30, 40) keeps the gain: bins 0.0402 / 0.0466 / 0.0519, mean 0.0423
        (no taper 0.0402 / 0.0468 / 0.0522; (20, 35): 0.0402 / 0.0467 / 0.0526).
    max_rounds: maximum contour update rounds after the initial fit (adaptive/candidates).
    energy_tol: a round must lower the energy by this fraction to continue.
    max_iter: L-BFGS-B iteration cap of the first solve (cold or warm start).
    refit_iter: L-BFGS-B iteration cap of each contour round's refit.
    gtol: L-BFGS-B projected gradient tolerance (in the preconditioned variables, where the
        Hessian is ~ the identity); ftol: L-BFGS-B energy change tolerance (relative, but absolute
        below E = 1, where fits are); refit_ftol: the same for the refits of contour rounds.
    unfitted_expressions: expression shapes held at 0 by the fit (default: the eye-gaze shapes,
        which 68 landmarks cannot observe); the editor's sliders still set them.
    max_contact_distance: a contact point farther than this many face sizes from its landmark
        (a normal turned across the face) is replaced by the nearest hull point.
    candidate_region, candidate_max_y, candidate_center_x, candidate_center_min_y, candidate_jaw_margin,
        candidate_lateral_margin, candidate_rings:
        the contour candidate vertices (see :func:`faceedit.fit.contour.contour_region` and
        :func:`faceedit.fit.contour.silhouette_vertices`).
    """

    identity_prior: float = 2e-3
    expression_prior: float = 1.5e-2  # measured, see above
    contour_weight: float = 4.0  # measured, see above
    initial_contour_weight: float = 1.0
    contour_weight_yaw: tuple[float, float] = (30.0, 40.0)
    max_rounds: int = 6
    energy_tol: float = 1e-2
    max_iter: int = 100
    refit_iter: int = 25
    gtol: float = 1e-4
    ftol: float = 1e-6
    refit_ftol: float = 1e-5
    candidate_region: str = "narrow_face"
    candidate_max_y: float = C.CANDIDATE_MAX_Y
    candidate_center_x: float = C.CENTER_X
    candidate_center_min_y: float = C.CENTER_MIN_Y
    candidate_jaw_margin: float | None = C.JAW_MARGIN
    candidate_lateral_margin: float | None = None
    max_contact_distance: float = 0.5
    candidate_rings: int = 2
    unfitted_expressions: tuple[str, ...] = GAZE_SHAPES

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not np.isfinite(v):
                raise FitError(f"FitOptions.{f.name} must be finite")
        if len(self.contour_weight_yaw) != 2 or not (0 <= self.contour_weight_yaw[0] <= self.contour_weight_yaw[1]):
            raise FitError("FitOptions.contour_weight_yaw must be (full, one) degrees with 0 <= full <= one")
        if (self.identity_prior < 0 or self.expression_prior < 0 or self.contour_weight < 0
                or self.initial_contour_weight < 0):
            raise FitError("FitOptions priors and weights must be >= 0")
        if self.max_iter < 1 or self.refit_iter < 1 or self.max_rounds < 0:
            raise FitError("FitOptions bounds and iteration counts must be positive")


# -- input checks ------------------------------------------------------------------------------

def validate_landmarks(landmarks) -> np.ndarray:
    """(68,2) finite, non-degenerate px landmarks as float64, or FitError saying what is wrong."""
    try:
        L = np.array(landmarks, dtype=np.float64)
    except (TypeError, ValueError):
        raise FitError("landmarks must be a (68, 2) array of pixel coordinates") from None
    if L.ndim != 2 or L.shape[1] != 2:
        raise FitError(f"landmarks must have shape (68, 2), got {L.shape}")
    if L.shape[0] != N_LANDMARKS:
        raise FitError(f"the fit needs the 68 iBUG landmarks, got {L.shape[0]} points")
    bad = ~np.all(np.isfinite(L), axis=1)
    if bad.any():
        raise FitError(f"landmarks {', '.join(map(str, np.flatnonzero(bad)))} are not finite numbers (NaN or inf)")
    c = L - L.mean(0)
    sv = np.linalg.svd(c, compute_uv=False)
    if sv[0] < 1e-6:
        raise FitError("all landmarks are at the same point; a face needs its 68 points spread out")
    if sv[1] < 1e-3 * sv[0]:
        raise FitError("the landmarks lie on one line; a face needs its 68 points spread in 2D")
    inner = L[INNER] - L[INNER].mean(0)
    if np.linalg.svd(inner, compute_uv=False)[1] < 1e-3 * sv[0]:
        raise FitError("the inner landmarks (eyebrows, eyes, nose, mouth) lie on one line or point")
    if face_size(L) < 2.0:
        raise FitError("the landmarks span less than 2 px; the face is too small to fit")
    return L


# -- the model restricted to every vertex a correspondence may use --------------------------------

@dataclass(frozen=True)
class FitBasis:
    """The model restricted once to every vertex the fitter evaluates.

    ``rows`` a :class:`ShapeRows` over the landmark, jawline and contour-candidate vertices;
    ``row`` (N,) position of a model vertex in ``rows`` (-1 if absent); ``candidates`` the
    contour :class:`~faceedit.fit.contour.CandidateSet`; ``stencil_neutral`` (m,3) and
    ``stencil_matrix`` (3m, K) float32 evaluate the candidates' stencil vertices (for the hull
    and the normals, where float32 is plenty).
    """

    rows: ShapeRows
    row: np.ndarray
    candidates: C.CandidateSet
    stencil_neutral: np.ndarray
    stencil_matrix: np.ndarray

    def take(self, ids: np.ndarray) -> ShapeRows:
        """The rows of model vertices ``ids`` (k,) (all must be in the basis)."""
        r = self.row[np.asarray(ids, np.int64)]
        if np.any(r < 0):
            raise FitError("internal: a correspondence vertex is outside the fitter's basis")
        return self.rows.take(r)

    def stencil_vertices(self, identity: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """The candidates' stencil vertices (m,3) cm (float64 from a float32 product)."""
        w = np.concatenate([identity, expression]).astype(np.float32)
        return (self.stencil_neutral + (self.stencil_matrix @ w).reshape(-1, 3)).astype(np.float64)


def candidate_args(options: FitOptions | None = None) -> tuple:
    """The arguments after ``model`` of :func:`~faceedit.fit.contour.contour_candidates` for ``options``."""
    o = options or FitOptions()
    return (o.candidate_region, o.candidate_max_y, o.candidate_center_x, o.candidate_center_min_y,
            o.candidate_jaw_margin, o.candidate_lateral_margin, o.candidate_rings)


def seed_candidates(model, candidates: C.CandidateSet, options: FitOptions | None = None) -> None:
    """Give the model a precomputed contour :class:`~faceedit.fit.contour.CandidateSet` for
    ``options`` (e.g. from the compiled model file), so :func:`prepare` skips the slow search."""
    model._cache[C.candidates_key(*candidate_args(options))] = candidates


def fit_basis(model, options: FitOptions) -> FitBasis:
    """The :class:`FitBasis` of a model (cached on it per candidate region)."""
    key = ("fit.basis", options.candidate_region, float(options.candidate_max_y), float(options.candidate_center_x),
           float(options.candidate_center_min_y), options.candidate_jaw_margin, options.candidate_lateral_margin,
           int(options.candidate_rings))
    cache = getattr(model, "_cache", None)
    if cache is not None and key in cache:
        return cache[key]
    cand = C.contour_candidates(model, *candidate_args(options))
    ids = np.unique(np.concatenate([
        model.landmark_vertices, model.jawline_right_extended, model.jawline_left_extended, cand.ids
    ]).astype(np.int64))
    rows = ShapeRows.from_basis(model.restrict(ids))
    row = np.full(model.n_vertices, -1, np.int64)
    row[ids] = np.arange(ids.size)
    st = ShapeRows.from_basis(model.restrict(cand.stencil_ids))
    fb = FitBasis(rows, row, cand, st.neutral.astype(np.float32),
                  np.ascontiguousarray(st.matrix.reshape(-1, st.matrix.shape[2]), np.float32))
    if cache is not None:
        cache[key] = fb
    return fb


# -- one L-BFGS-B solve ------------------------------------------------------------------------------

class Preconditioner:
    """Affine change of variables ``theta = theta0 + T @ z`` for L-BFGS-B.

    From the Gauss-Newton Hessian ``H`` at ``theta0`` (unknowns ordered [pose+identity (n_u),
    expression (n_e)]): the unbounded block gets ``T_u = L^-T`` (``H_uu = L L^T``), the expression
    weights a diagonal scale ``D_e`` (1/sqrt of the diagonal of the Schur complement) plus the
    coupling ``G = -H_uu^-1 H_ue D_e`` that moves pose/identity with them, so ``T^T H T`` is block
    diagonal with unit diagonal. Each expression weight stays a single bounded variable
    (``z_e`` in ``[(0 - e0)/D_e, (1 - e0)/D_e]``), which L-BFGS-B needs.
    """

    def __init__(self, H: np.ndarray, theta0: np.ndarray, n_u: int):
        self.theta0 = np.asarray(theta0, np.float64).copy()
        self.n_u = n_u
        Huu = H[:n_u, :n_u].copy()
        Hue = H[:n_u, n_u:]
        Hee = H[n_u:, n_u:]
        Huu[np.diag_indices(n_u)] += 1e-10 * max(float(np.trace(Huu)) / n_u, 1e-300)
        try:
            Lc = np.linalg.cholesky(Huu)
        except np.linalg.LinAlgError:
            raise FitError("the landmarks do not determine the pose and shape (singular system)") from None
        L_inv, info = _dtrtri(Lc, lower=1)  # the triangular inverse (~4x faster than np.linalg.inv)
        if info != 0:
            raise FitError("the landmarks do not determine the pose and shape (singular system)")
        L_inv = np.tril(L_inv)
        self.T_u = np.ascontiguousarray(L_inv.T)  # L^-T
        X = self.T_u @ (L_inv @ Hue)  # H_uu^-1 H_ue
        S = np.diag(Hee) - np.einsum("ij,ij->j", Hue, X)
        floor = 1e-8 * max(float(S.max()), 1e-12)
        self.D_e = 1.0 / np.sqrt(np.maximum(S, floor))
        self.G = -X * self.D_e
        self.T_u_t = np.ascontiguousarray(L_inv)
        self.G_t = np.ascontiguousarray(self.G.T)

    def recentered(self, theta0: np.ndarray) -> "Preconditioner":
        """The same change of variables around a new start ``theta0`` (for the next round)."""
        out = object.__new__(Preconditioner)
        out.__dict__.update(self.__dict__)
        out.theta0 = np.asarray(theta0, np.float64).copy()
        return out

    def theta(self, z: np.ndarray) -> np.ndarray:
        """z (n,) -> theta (n,)."""
        n_u = self.n_u
        out = self.theta0.copy()
        out[:n_u] += self.T_u @ z[:n_u] + self.G @ z[n_u:]
        out[n_u:] += self.D_e * z[n_u:]
        return out

    def gradient(self, g: np.ndarray) -> np.ndarray:
        """dE/dtheta (n,) -> dE/dz = T^T dE/dtheta (n,)."""
        n_u = self.n_u
        out = np.empty_like(g)
        out[:n_u] = self.T_u_t @ g[:n_u]
        out[n_u:] = self.G_t @ g[:n_u] + self.D_e * g[n_u:]
        return out


def solve(energy: LandmarkEnergy, theta0: np.ndarray, options: FitOptions, max_iter: int,
          should_cancel: Callable[[], bool] | None = None,
          preconditioner: Preconditioner | None = None, ftol: float | None = None,
          upper: np.ndarray | None = None) -> tuple[np.ndarray, float, Preconditioner]:
    """Minimize ``energy`` from ``theta0`` with L-BFGS-B and analytic gradients -> (theta, E, P).

    Runs in the preconditioned variables of :class:`Preconditioner`, which cuts the iterations
    needed by two orders of magnitude on this badly scaled problem. It is built at theta0 unless
    one is given (a previous round's, recentered: any invertible change of variables is exact,
    a slightly stale one only costs iterations); the one used is returned for the next round.
    """
    n_u = N_POSE + energy.k_id
    ub = np.ones(theta0.shape[0] - n_u) if upper is None else np.asarray(upper, np.float64)
    x0 = np.asarray(theta0, np.float64).copy()
    x0[n_u:] = np.clip(x0[n_u:], 0.0, ub)
    if preconditioner is None:
        pre = Preconditioner(energy.gauss_newton_hessian(x0), x0, n_u)
    else:
        pre = preconditioner.recentered(x0)
    calls = [0]

    def f(z):
        calls[0] += 1
        if should_cancel is not None and calls[0] % 25 == 0 and should_cancel():
            raise Cancelled("fit cancelled")
        e, g = energy.value_and_grad(pre.theta(z))
        return e, pre.gradient(g)

    e0 = x0[n_u:]
    lo = np.concatenate([np.full(n_u, -np.inf), -e0 / pre.D_e])
    hi = np.concatenate([np.full(n_u, np.inf), (ub - e0) / pre.D_e])
    z = lbfgsb(f, np.zeros_like(x0), lo, hi, int(max_iter), options.gtol, options.ftol if ftol is None else ftol)
    theta = pre.theta(np.asarray(z, np.float64))
    theta[n_u:] = np.clip(theta[n_u:], 0.0, ub)  # round-off of the affine map
    e, _ = energy.value_and_grad(theta)
    if not (np.all(np.isfinite(theta)) and np.isfinite(e)):
        raise FitError("the fit diverged (non-finite parameters); check the landmarks")
    return theta, float(e), pre


def lbfgsb(fun: Callable, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int, gtol: float,
           ftol: float, maxcor: int = 10, maxls: int = 20) -> np.ndarray:
    """L-BFGS-B from ``x0`` (n,) within ``lo`` <= x <= ``hi`` (n,) (+-inf: unbounded) of
    ``fun(x) -> (f, grad (n,))`` -> the last iterate x (n,).

    The same iterates as ``scipy.optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", ...)`` (its
    loop over scipy's ``setulb`` step, without the wrapper: no per-call bookkeeping, bound codes
    from arrays instead of a Python loop over the variables; ~2 ms of a ~17 ms fit).  Falls back to
    ``minimize`` where scipy's private step has another signature (scipy < 1.15)."""
    global _SETULB
    n = x0.shape[0]
    x = np.array(np.clip(x0, lo, hi), dtype=np.float64)
    if _SETULB is not False:
        try:
            from scipy.optimize import _lbfgsb

            _SETULB = _lbfgsb.setulb
        except (ImportError, AttributeError):  # pragma: no cover - scipy layout
            _SETULB = False
    if _SETULB is not False:
        low, up = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
        fl, fu = np.isfinite(lo), np.isfinite(hi)
        nbd = np.zeros(n, np.int32)
        nbd[fl & fu], nbd[fl & ~fu], nbd[~fl & fu] = 2, 1, 3
        f = np.array(0.0, dtype=np.float64)
        g = np.zeros(n, np.float64)
        wa = np.zeros(2 * maxcor * n + 5 * n + 11 * maxcor * maxcor + 8 * maxcor, np.float64)
        iwa = np.zeros(3 * n, np.int32)
        task, ln_task = np.zeros(2, np.int32), np.zeros(2, np.int32)
        lsave, isave, dsave = np.zeros(4, np.int32), np.zeros(44, np.int32), np.zeros(29, np.float64)
        factr = ftol / np.finfo(float).eps
        iterations = 0
        while True:
            try:
                _SETULB(maxcor, x, low, up, nbd, f, g, factr, gtol, wa, iwa, task, lsave, isave, dsave, maxls, ln_task)
            except TypeError:  # another signature of the private step: use the public API
                if iterations or task[0] != 0:
                    raise
                _SETULB = False
                x = np.array(np.clip(x0, lo, hi), dtype=np.float64)
                break
            if task[0] == 3:  # f and g at x
                fx, gx = fun(x.copy())
                f = float(fx)
                g = np.asarray(gx, np.float64)
            elif task[0] == 1:  # a new iterate
                iterations += 1
                if iterations >= max_iter:
                    task[0], task[1] = 5, 504
            else:
                return x
    res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=Bounds(lo, hi),
                   options={"maxiter": int(max_iter), "gtol": gtol, "ftol": ftol, "maxcor": maxcor, "maxls": maxls})
    return np.asarray(res.x, np.float64)


_SETULB = None  # scipy's L-BFGS-B step once found; False: use scipy.optimize.minimize


# -- state of the rounds loop --------------------------------------------------------------------

@dataclass(frozen=True)
class _State:
    pose: Pose
    identity: np.ndarray
    expression: np.ndarray
    landmark_vertices: np.ndarray
    energy: float


def effective_contour_weight(options: FitOptions, yaw_deg: float) -> float:
    """The contour weight of an adaptive/candidates fit at |yaw| (FitOptions.contour_weight_yaw)."""
    full, one = options.contour_weight_yaw
    a = abs(float(yaw_deg))
    if a <= full:
        return options.contour_weight
    f = 0.0 if a >= one else (one - a) / (one - full)
    return 1.0 + f * (options.contour_weight - 1.0)


def _state_energy(fb: FitBasis, targets: np.ndarray, state: _State, size: float, options: FitOptions) -> float:
    """The energy of ``state`` with its correspondences and ``options``' weights."""
    energy = LandmarkEnergy(fb.take(state.landmark_vertices), targets, state.pose, size,
                            Priors(options.identity_prior, options.expression_prior), _weights(options))
    return float(energy.value_and_grad(energy.pack(state.identity, state.expression))[0])


def _weights(options: FitOptions, contour_weight: float | None = None) -> np.ndarray:
    w = np.ones(N_LANDMARKS)
    w[CONTOUR] = options.contour_weight if contour_weight is None else contour_weight
    return w


def refit(fb: FitBasis, targets: np.ndarray, state: _State, landmark_vertices: np.ndarray,
          size: float, options: FitOptions, max_iter: int, should_cancel=None,
          preconditioner: Preconditioner | None = None, ftol: float | None = None,
          contour_weight: float | None = None, upper: np.ndarray | None = None) -> tuple[_State, Preconditioner]:
    """Fit pose and weights with the given correspondences, starting from ``state``
    (-> the new state and the preconditioner used, for the next round). ``contour_weight``
    overrides ``options.contour_weight`` for this solve; the state's energy is always the one
    with ``options.contour_weight``."""
    priors = Priors(options.identity_prior, options.expression_prior)
    energy = LandmarkEnergy(fb.take(landmark_vertices), targets, state.pose, size, priors,
                            _weights(options, contour_weight))
    theta0 = energy.pack(state.identity, state.expression)
    theta, e, pre = solve(energy, theta0, options, max_iter, should_cancel, preconditioner, ftol, upper)
    ident, expr = energy.split(theta)
    if contour_weight is not None and contour_weight != options.contour_weight:
        e, _ = LandmarkEnergy(fb.take(landmark_vertices), targets, state.pose, size, priors,
                              _weights(options)).value_and_grad(theta)
        e = float(e)
    return _State(energy.pose(theta), ident, expr, np.asarray(landmark_vertices, np.int64).copy(), e), pre


# -- contour updates -----------------------------------------------------------------------------------

def candidate_geometry(fb: FitBasis, state: _State) -> tuple[np.ndarray, np.ndarray]:
    """Projected contour candidates (n,2) px and their model-space unit normals (n,3)."""
    verts = fb.stencil_vertices(state.identity, state.expression)  # (m,3) stencil vertices
    n_cand = fb.candidates.ids.size
    normals = C.vertex_normals(verts, fb.candidates.stencil_triangles)[:n_cand]
    return project(verts[:n_cand], state.pose), normals


def adaptive_update(fb: FitBasis, targets: np.ndarray, state: _State, options: FitOptions) -> ContourRound:
    """Algorithm 1, one step: new correspondences for iBUG 0-16 from the hull of the projected
    candidates, the normals of the target contour, their contact points and visibility.
    The round's ``energy`` is ``state``'s until the refit with the new correspondences replaces it."""
    projected, normals3 = candidate_geometry(fb, state)
    hull_idx = C.convex_hull(projected)
    hull = projected[hull_idx]
    center = targets[INNER].mean(0)
    nrm = C.contour_normals(targets[CONTOUR], center)
    contacts = C.contact_points(targets[CONTOUR], nrm, hull, max_distance=options.max_contact_distance * face_size(targets))
    visible = C.visible_mask(normals3, state.pose.rotation)
    chosen_local = C.nearest_visible(contacts, projected, visible)
    chosen = fb.candidates.ids[chosen_local]
    lv = state.landmark_vertices.copy()
    lv[CONTOUR] = chosen
    return ContourRound(hull, nrm, contacts, chosen, fb.candidates.ids[visible], lv, state.energy)


def candidates_update(model, fb: FitBasis, targets: np.ndarray, state: _State) -> ContourRound:
    """eos-style step: iBUG 0-7 / 9-16 take the nearest projected jawline candidate of their side."""
    right = np.asarray(model.jawline_right_extended, np.int64)
    left = np.asarray(model.jawline_left_extended, np.int64)
    proj = project(fb.take(np.concatenate([right, left])).vertices(state.identity, state.expression), state.pose)
    ir, il = C.nearest_jawline_candidates(targets[CONTOUR], proj[: right.size], proj[right.size:])
    lv = state.landmark_vertices.copy()
    lv[C.RIGHT_CONTOUR] = right[ir]
    lv[C.LEFT_CONTOUR] = left[il]
    empty = np.zeros((0, 2))
    return ContourRound(empty, empty, empty, lv[CONTOUR].copy(), np.zeros(0, np.int64), lv, state.energy)


def _initial_round(state: _State) -> ContourRound:
    empty = np.zeros((0, 2))
    return ContourRound(empty, empty, empty, state.landmark_vertices[CONTOUR], np.zeros(0, np.int64),
                        state.landmark_vertices, state.energy)


# -- the public entry point -----------------------------------------------------------------------

def fit_face(
    model,
    landmarks,
    method: str = "adaptive",
    options: FitOptions | None = None,
    init: FitResult | None = None,
    progress: Callable[[int, float], None] | None = None,
    should_cancel: Callable[[], bool] | None = None,
) -> FitResult:
    """Fit the model's pose, identity and expression to 68 iBUG landmarks (68,2) px.

    ``method`` "adaptive" | "fixed" | "candidates" (see the module docstring); ``options`` a
    :class:`FitOptions`; ``init`` a previous FitResult to warm start from (its pose, weights and,
    for the same method, correspondences); ``progress(round, energy)`` is called after each round
    (round 0 = initial fit); ``should_cancel()`` is polled and a True answer raises Cancelled.
    Raises FitError on degenerate landmarks.  ``fit_ms`` of the result is the fit alone: the
    one-off per-model caches (:func:`prepare`) built by a first fit are not counted.
    """
    t_start = time.perf_counter()
    if method not in METHODS:
        raise FitError(f"unknown fit method {method!r}; use one of {', '.join(METHODS)}")
    options = options or FitOptions()
    targets = validate_landmarks(landmarks)
    if init is not None and not isinstance(init, FitResult):
        raise FitError("init must be a FitResult from a previous fit")
    if init is not None and (init.identity.shape[0] != model.n_identity or init.expression.shape[0] != model.n_expression):
        raise FitError("init was fitted with a different face model")

    def check_cancel():
        if should_cancel is not None and should_cancel():
            raise Cancelled("fit cancelled")

    check_cancel()
    size = face_size(targets)
    with single_threaded_blas():
        t_basis = time.perf_counter()
        fb = fit_basis(model, options)
        t_start += time.perf_counter() - t_basis  # a first fit builds the caches: not the fit's time
        lv0 = np.asarray(model.landmark_vertices, np.int64).copy()
        own_correspondences = False
        if init is not None:
            if init.method == method and init.landmark_vertices.shape == (N_LANDMARKS,) and np.all(fb.row[init.landmark_vertices] >= 0):
                lv0 = init.landmark_vertices.astype(np.int64).copy()
                own_correspondences = True
            start = _State(init.pose, init.identity.copy(), init.expression.copy(), lv0, np.inf)
        else:
            mean_lm = model.neutral[lv0[INNER]].astype(np.float64)
            pose0 = initial_pose(mean_lm, targets[INNER])
            start = _State(pose0, np.zeros(model.n_identity), np.zeros(model.n_expression), lv0, np.inf)
        iters = options.max_iter  # a cap: the first solve stops when converged
        # round 0 with the fixed ICT contour vertices of an adaptive/candidates fit: a softer
        # contour weight (FitOptions.initial_contour_weight); its preconditioner then does not
        # fit the contour rounds' weights, so round 1 builds its own
        # (the contour weight of all rounds tapers at large yaw: FitOptions.contour_weight_yaw)
        w0 = None
        if method != "fixed":
            if own_correspondences:
                options = replace(options, contour_weight=effective_contour_weight(options, init.pose.yaw))
            else:
                w0 = options.initial_contour_weight
        upper = expression_upper_bounds(model.expression_names, options)
        state, pre = refit(fb, targets, start, lv0, size, options, iters, should_cancel, contour_weight=w0, upper=upper)
        if w0 is not None:
            options = replace(options, contour_weight=effective_contour_weight(options, state.pose.yaw))
            state = replace(state, energy=_state_energy(fb, targets, state, size, options))
            pre = None
        rounds = [_initial_round(state)]
        if progress is not None:
            progress(0, state.energy)
        best = state
        if method != "fixed":
            # rounds >= 1 carry the method's own contour correspondences; the result is the best of
            # them (round 0 only initializes, unless a warm start already used this method)
            best = state if init is not None and init.method == method else None
            current = state
            for k in range(1, options.max_rounds + 1):
                check_cancel()
                if method == "adaptive":
                    upd = adaptive_update(fb, targets, current, options)
                else:
                    upd = candidates_update(model, fb, targets, current)
                if best is not None and np.array_equal(upd.landmark_vertices, current.landmark_vertices):
                    rounds.append(upd)
                    if progress is not None:
                        progress(k, current.energy)
                    break
                new, pre_k = refit(fb, targets, current, upd.landmark_vertices, size, options, options.refit_iter,
                                   should_cancel, pre, options.refit_ftol, upper=upper)
                if pre is None:
                    pre = pre_k
                rounds.append(replace(upd, energy=new.energy))
                if progress is not None:
                    progress(k, new.energy)
                if best is None:
                    best, enough = new, True
                else:
                    enough = new.energy < best.energy * (1.0 - options.energy_tol)
                    if new.energy < best.energy:
                        best = new
                current = best
                if not enough:
                    break
            if best is None:  # max_rounds == 0
                best = state
        final = best
        lm2 = project(fb.take(final.landmark_vertices).vertices(final.identity, final.expression), final.pose)
    residuals = np.linalg.norm(lm2 - targets, axis=1)
    return FitResult(
        pose=final.pose,
        identity=final.identity,
        expression=final.expression,
        expression_names=tuple(model.expression_names),
        method=method,
        landmark_vertices=final.landmark_vertices,
        target_landmarks=targets,
        landmarks_2d=lm2,
        residuals=residuals,
        energy=final.energy,
        rounds=rounds,
        fit_ms=(time.perf_counter() - t_start) * 1000.0,
    )


def prepare(model, options: FitOptions | None = None) -> None:
    """Build the fitter's per-model caches now (~0.5 s once per model) instead of in the first
    fit; the editor can call it right after loading the model, e.g. in a worker thread."""
    with single_threaded_blas():
        fit_basis(model, options or FitOptions())
