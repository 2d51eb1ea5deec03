"""Wrinkle neutralization and synthesis (Hong et al. 2020, Sec. 2.2.2) as a ``texture_hook`` of
:func:`faceedit.expression.synthesize.synthesize`: they change the filled atlas texture (UV space),
so the renderer warps them to the output geometry like the rest of the skin.

No Qt.  Per region, the *wrinkle layer* is the luminance contrast Y / (local mean of Y) - 1
(:func:`contrast`: the same high-pass detail the features see, without the skin colour).  A
region is changed in two steps:

1. **How much**: the wrinkle energy it should have (:meth:`WrinkleHook.goal_energy`): the photo's
   own energy (:func:`faceedit.wrinkles.features.wrinkle_energy` over the region's mask) moved by
   the blend amount x the median change between the two expressions among the table's people
   (Eq. 6's nearest ``PEERS`` or all of them, ``POOL``; as a ratio or a difference, ``CHANGE``).
   Where that change goes the wrong way (a synthesis that would remove wrinkles, a neutralization
   that would add them) the region is left alone.
2. **Which wrinkles**: the matched table patch's layer, mixed with the photo's own
   (``c_new = alpha c_own + beta c_patch``; neutralization rebuilds the layer from both, ``MIX``,
   synthesis keeps the photo's and adds the donor's), at the amount that reaches the goal energy
   (:func:`plan_region`, solved on the measure itself), applied as a brightness factor
   ``(1 + c_new) / (1 + c_own)`` of the texture restricted to the detail band (``DETAIL_SIGMA``:
   the factor over its local mean, so tone and shading stay) and faded by the region's soft mask
   (zero in the eye openings and lips), then Poisson-blended into the texture
   (:func:`faceedit.render.poisson.poisson_blend`), so skin tone and lighting stay the photo's and
   no seam shows.

- **Neutralization** (the photo's expression -> less of it): the photo's patches are matched
  (Eq. 6, :mod:`faceedit.wrinkles.match`) against the rows of the photo's expression; the matched
  person's *neutral* patches give the layer; blend amount = ``STRENGTH`` x the share of the photo's
  expression the target drops (1 for a full neutralization).
- **Synthesis** (-> another expression): the (neutralized) face is matched against the neutral rows
  of the people who have the target expression; that person's target patches give the layer; blend
  amount = ``SYNTHESIS_STRENGTH`` x the target's intensity (its weights projected on the
  expression's preset, in [0, 1]).

The expressions are named by the table's vocabulary: the photo's expression is given
(``source=``) or the table expression whose rows its patches match best (Eq. 6 distance; the fitted
weights of a real smile are often too weak to tell); the target is given (``target=``) or read from
the target weights (:func:`expression_label`: the preset they are most of; neutral below
``NEUTRAL_BELOW``).
"""

from __future__ import annotations

import threading
import time
import weakref
from dataclasses import dataclass, field, replace

import numpy as np

from faceedit.wrinkles.regions import PATCH_SIZE, REGIONS, keep_out_polygons, region_boxes, region_mask, skin_tile_of

NEUTRAL = "neutral"
#: below this intensity of every preset, weights count as neutral
NEUTRAL_BELOW = 0.2
#: local-mean scale of the wrinkle layer, in patch px (as the features' MEAN_SIGMA)
LAYER_SIGMA = 6.0
#: the layer may darken or brighten a texel by at most these factors (hair, lashes in a box stay sane)
RATIO = (0.6, 1.6)
#: the share of the predicted wrinkle-energy change applied, neutralization and synthesis (x the
#: expression's amount): chosen on the even-numbered London people by benchmarks/bench_wrinkles.py
#: loo (the odd ones are the report)
STRENGTH = 1.0
SYNTHESIS_STRENGTH = 0.75
#: how a region's goal energy is predicted from the table: the median change between the photo's and
#: the target's expression over ``POOL`` people, as a ratio (x the photo's energy) or a difference
#: (+ the photo's energy); per task (neutralize, synthesize)
CHANGE = {"neutralize": "ratio", "synthesize": "difference"}
#: the people the change is the median over, per task: "all" (every table person with both
#: expressions but the excluded one) or "peers" (Eq. 6's ``PEERS`` nearest)
POOL = {"neutralize": "peers", "synthesize": "all"}
#: how many of Eq. 6's nearest people are the peers
PEERS = 10
#: the regions each task changes
CHANGED = {"neutralize": REGIONS, "synthesize": REGIONS}
#: neutralization: the share of the region's rebuilt layer taken from the matched neutral patch (the
#: rest is the photo's own, attenuated); synthesis keeps the photo's own layer and adds the donor's
MIX = 0.5
#: the detail band per task: the brightness factor is divided by its local mean at this scale (patch
#: px), so tone and shading stay the photo's (0 = off)
DETAIL_SIGMA = {"neutralize": 3.0, "synthesize": 1.5}

def contrast(lum: np.ndarray, sigma: float) -> np.ndarray:
    """(h,w) luminance -> (h,w) float32 Y / Gaussian(Y, sigma) - 1 (the wrinkle layer)."""
    import cv2

    y = np.asarray(lum, np.float32)
    m = cv2.GaussianBlur(y, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    return y / np.maximum(m, 4.0) - 1.0


def preset_vectors(names) -> dict[str, np.ndarray]:
    """{preset name: (K,) weights} of the builtin and user presets, over the model's shape ``names``."""
    from faceedit.expression.presets import list_presets, weights_vector

    out = {}
    for p in list_presets():
        try:
            out[p.name] = weights_vector(p.weights, names)
        except Exception:  # a preset naming shapes this model lacks: not usable here
            continue
    return out


def intensity(weights: np.ndarray, preset: np.ndarray) -> float:
    """How much of ``preset`` (K,) the weights (K,) hold: <w, p> / <p, p>, clipped to [0, 1]."""
    pp = float(np.dot(preset, preset))
    return 0.0 if pp <= 0 else float(np.clip(np.dot(weights, preset) / pp, 0.0, 1.0))


def expression_label(weights: np.ndarray, presets: dict[str, np.ndarray], allowed=None) -> tuple[str, float]:
    """The expression the weights are most of, among ``allowed`` names (default all presets) ->
    (name, intensity); (``neutral``, 0) when every intensity is below ``NEUTRAL_BELOW``."""
    best, amount = NEUTRAL, 0.0
    for name, vec in presets.items():
        if name == NEUTRAL or (allowed is not None and name not in allowed):
            continue
        a = intensity(np.asarray(weights, np.float64), vec)
        if a > amount:
            best, amount = name, a
    return (best, amount) if amount >= NEUTRAL_BELOW else (NEUTRAL, 0.0)


def layer_ratio(c_own: np.ndarray, c_donor: np.ndarray, wgt: np.ndarray, alpha: float, beta: float,
                detail_sigma: float = 0.0) -> np.ndarray:
    """The brightness factor (h,w) float32 that turns a region's own wrinkle layer ``c_own`` (h,w)
    into ``c_new = c_own + wgt ((alpha - 1) c_own + beta c_donor)`` (``wgt`` (h,w) the soft region
    mask): ``(1 + c_new) / (1 + c_own)`` within ``RATIO``.  ``detail_sigma`` > 0 (px): the factor is
    divided by its own Gaussian local mean at that scale, so only the detail band changes and the
    region's low frequencies (skin tone, shading: what costs identity) stay the photo's."""
    import cv2

    a = np.float32(alpha) - 1.0
    c_new = c_own + wgt * (a * c_own + np.float32(beta) * c_donor)
    ratio = np.clip((1.0 + c_new) / np.maximum(1.0 + c_own, 0.05), RATIO[0], RATIO[1]).astype(np.float32)
    if detail_sigma > 0:
        ratio = ratio / np.maximum(cv2.GaussianBlur(ratio, (0, 0), float(detail_sigma), borderType=cv2.BORDER_REFLECT), 0.1)
        ratio = np.clip(ratio, RATIO[0], RATIO[1])
    return ratio


def blend_layer(image: np.ndarray, box, tile: int, layer: np.ndarray, amount: float, keep_out=None,
                poisson: bool = True, detail_sigma: float = DETAIL_SIGMA["neutralize"]) -> np.ndarray:
    """Move the wrinkle layer of ``image``'s region ``box`` toward ``layer`` (a patch's contrast,
    (h,w) float32 at ``PATCH_SIZE``) by ``amount`` in [0, 1] (1: the donor's layer where the mask is
    full; ``sqrt(1 - amount)`` of the own and ``sqrt(amount)`` of the donor's between, so the energy
    moves about linearly) -> the new atlas image (:func:`blend_mixed`)."""
    a = float(np.clip(amount, 0.0, 1.0))
    return blend_mixed(image, box, tile, layer, float(np.sqrt(1.0 - a)), float(np.sqrt(a)), keep_out, poisson,
                       detail_sigma)


def blend_mixed(image: np.ndarray, box, tile: int, layer: np.ndarray, alpha: float, beta: float,
                keep_out=None, poisson: bool = True, detail_sigma: float = 0.0) -> np.ndarray:
    """Give ``image``'s region ``box`` (atlas image (H,W,3) uint8, skin tile ``tile`` px) the wrinkle
    layer ``alpha`` x its own + ``beta`` x ``layer`` (a patch's contrast, (h,w) float32 at
    ``PATCH_SIZE``), faded out by the region's soft mask (:func:`layer_ratio`; ``detail_sigma`` in
    patch px) and Poisson-blended -> the new atlas image (H,W,3) uint8 (a copy; outside the box
    unchanged)."""
    import cv2

    from faceedit.render.poisson import poisson_blend
    from faceedit.wrinkles.features import luminance, patch_to_texture

    out = np.array(image, copy=True)
    if alpha == 1.0 and beta == 0.0:
        return out
    wgt, (y0, y1, x0, x1) = region_mask(box, image.shape[:2], tile, keep_out=keep_out)
    if wgt.size == 0 or wgt.max() <= 0:
        return out
    pw, ph = PATCH_SIZE[box.name]
    m = patch_to_texture(box, tile, (pw, ph))
    m[0, 2] -= x0
    m[1, 2] -= y0
    c_patch = cv2.warpAffine(np.asarray(layer, np.float32), m, (x1 - x0, y1 - y0), flags=cv2.INTER_CUBIC,
                             borderMode=cv2.BORDER_REFLECT)
    win = out[y0:y1, x0:x1].astype(np.float32)
    scale = float(m[0, 0])
    c_own = contrast(luminance(win), LAYER_SIGMA * scale)
    ratio = layer_ratio(c_own, c_patch, wgt, alpha, beta, detail_sigma * scale)
    guide = win * ratio[:, :, None]
    region = wgt > 0.02
    if poisson:
        guide = poisson_blend(win, guide, region)
    else:
        guide = np.where(region[:, :, None], guide, win)
    out[y0:y1, x0:x1] = np.clip(guide + 0.5, 0, 255).astype(np.uint8)
    return out


def plan_region(own: np.ndarray, c_donor: np.ndarray, mask: np.ndarray, region: str, goal: float, mix: float | None,
                detail_sigma: float = 0.0, t_max: float = 3.0) -> tuple[float, float, float]:
    """How much of the photo's own layer (alpha) and of the donor's layer ``c_donor`` (beta) make
    the region's wrinkle energy (:func:`faceedit.wrinkles.features.luminance_energy` over ``mask``,
    the measure itself) equal ``goal``, simulated on the region's own patch ``own`` (h,w,3) ->
    (alpha, beta, the energy reached).  ``mix`` None: the photo's layer is kept whole and the donor's
    added (alpha = 1; for more wrinkles); else the layer is ``t (sqrt(1 - mix) c_own + sqrt(mix) c_donor')``
    with c_donor' the donor's layer at the photo's energy and t chosen (for fewer wrinkles: ``mix`` 0
    only attenuates the photo's own detail).  t is found on a quadratic model of E(t) checked by
    measurement (up to four evaluations); the best evaluated t is returned."""
    from faceedit.wrinkles.features import luminance, luminance_energy

    lum = luminance(own)
    c_own = contrast(lum, LAYER_SIGMA)
    w = np.asarray(mask, np.float32)
    e_own = luminance_energy(lum, region, w)
    e_donor = luminance_energy(np.float32(128.0) * (1.0 + c_donor), region, w)
    g0 = float(np.sqrt(e_own / max(e_donor, 1e-9))) if e_donor > 0 else 0.0
    region_px = w > 0.02

    def coef(t):
        if mix is None:
            return 1.0, t * g0
        return t * float(np.sqrt(1.0 - mix)), t * float(np.sqrt(mix)) * g0

    def energy(t):
        a, b = coef(t)
        ratio = layer_ratio(c_own, c_donor, w, a, b, detail_sigma)
        return luminance_energy(np.where(region_px, lum * ratio, lum), region, w)

    # first guess from E(t) ~ e0 + t^2 e_own (layers not correlated; e0 = e_own when adding, ~0 when
    # the layer is rebuilt), then a scaled guess on that model, then secant steps
    e0 = e_own if mix is None else 0.0
    t = float(np.clip(np.sqrt(max(goal - e0, 0.0) / max(e_own, 1e-9)), 0.0, t_max))
    pts = []
    for k in range(4):
        pts.append((t, energy(t)))
        if abs(pts[-1][1] - goal) <= 0.01 * max(goal, 1e-6):
            break
        if k == 0 or abs(pts[-1][0] - pts[-2][0]) < 1e-6 or abs(pts[-1][1] - pts[-2][1]) < 1e-9:
            c = (pts[-1][1] - e0) / max(t * t, 1e-9)
            nt = float(np.sqrt(max(goal - e0, 0.0) / c)) if c > 0 else t
        else:
            (ta, ea), (tb, eb) = pts[-2], pts[-1]
            nt = tb + (goal - eb) * (tb - ta) / (eb - ea)
        nt = float(np.clip(nt, 0.0, t_max))
        if abs(nt - t) < 1e-4:
            break
        t = nt
    best_t, best_e = min(pts, key=lambda p: abs(p[1] - goal))
    a, b = coef(best_t)
    return a, b, best_e


@dataclass
class WrinkleUse:
    """What the last hook call did: ``source``/``target`` expression names, the neutralization and
    synthesis ``amounts``, per step the Eq. 6 ``person``, ``rows`` {region: row id} and ``distance``,
    ``ms`` its time."""

    source: str = NEUTRAL
    target: str = NEUTRAL
    neutralize: dict = field(default_factory=dict)
    synthesize: dict = field(default_factory=dict)
    ms: float = 0.0

    def describe(self) -> str:
        """One line: which table rows were used, for what."""
        parts = [f"photo {self.source}, target {self.target}"]
        for what, d in (("neutralized", self.neutralize), ("synthesized", self.synthesize)):
            if d:
                rows = ", ".join(f"{r}={i}" for r, i in d["rows"].items())
                parts.append(f"{what} x{d['amount']:.2f} from person {d['person']} (Eq. 6 distance "
                             f"{d['distance']:.3f}; rows {rows})")
        if len(parts) == 1:
            parts.append("no wrinkle change")
        return "; ".join(parts) + f" [{self.ms:.0f} ms]"


class WrinkleHook:
    """``texture_hook(texture, context) -> texture`` over an open :class:`~faceedit.wrinkles.table.WrinkleTable`.

    ``source`` / ``target``: the photo's and the target's expression names (None: from the weights,
    :func:`expression_label`); ``weights``: Eq. 6's lambda (default ``match.LAMBDA``).

    Per region the hook first predicts the wrinkle energy the face should have: the photo's own
    energy moved by ``strength`` (neutralization; default ``STRENGTH``) or ``synthesis_strength``
    (synthesis; default ``SYNTHESIS_STRENGTH``, None = ``strength``) x the expression's amount of
    the median change between the two expressions among the table's people (``pool``: "all" or
    "peers", Eq. 6's ``peers`` nearest, per task, default ``POOL``; ``change`` {task: "ratio" |
    "difference"}, default ``CHANGE``).  A region is left alone where that change goes the wrong way (a synthesis that
    would remove wrinkles, a neutralization that would add them).  Then the matched person's patch
    gives the layer, at the amount that reaches the predicted energy (:func:`plan_region`; ``mix``:
    neutralization's donor share, default ``MIX``; ``detail_sigma``: one value or {task: value}, default
    ``DETAIL_SIGMA``); ``regions``
    {task: regions it changes}, default ``CHANGED``.
    ``neutralize`` / ``synthesize``: turn either step off; ``exclude_person``: leave that person's
    rows out (leave-one-out evaluation).  ``last`` is the :class:`WrinkleUse` of the latest call
    (the rows used)."""

    def __init__(self, table, *, source: str | None = None, target: str | None = None,
                 weights: dict[str, float] | None = None, strength: float = STRENGTH, neutralize: bool = True,
                 synthesize: bool = True, exclude_person: str | None = None, poisson: bool = True,
                 synthesis_strength: float | None = SYNTHESIS_STRENGTH, change: dict | None = None,
                 pool: dict | None = None, peers: int = PEERS, mix: float = MIX, detail_sigma: float | dict | None = None,
                 regions: dict | None = None):
        self.table = table
        self.source, self.target = source, target
        self.weights, self.strength = weights, float(strength)
        self.synthesis_strength = float(strength if synthesis_strength is None else synthesis_strength)
        self.do_neutralize, self.do_synthesize = neutralize, synthesize
        self.exclude_person = exclude_person
        self.poisson = poisson
        self.change = dict(CHANGE, **(change or {}))
        self.pool = dict(POOL, **(pool or {}))
        if set(self.change.values()) - {"ratio", "difference"} or set(self.pool.values()) - {"all", "peers"}:
            raise ValueError(f"change must be 'ratio' or 'difference' and pool 'all' or 'peers' (got {self.change}, {self.pool})")
        self.peers, self.mix = max(1, int(peers)), float(mix)
        if detail_sigma is None or isinstance(detail_sigma, dict):
            self.detail_sigma = {t: float(v) for t, v in dict(DETAIL_SIGMA, **(detail_sigma or {})).items()}
        else:
            self.detail_sigma = {t: float(detail_sigma) for t in DETAIL_SIGMA}
        self.regions = {t: tuple(v) for t, v in dict(CHANGED, **(regions or {})).items()}
        if any(set(v) - set(REGIONS) for v in self.regions.values()):
            raise ValueError(f"unknown wrinkle regions in {self.regions} (regions: {', '.join(REGIONS)})")
        self.last = WrinkleUse()
        self._lock = threading.Lock()
        self._indices: dict = {}
        self._presets: dict | None = None
        self._layers: dict = {}
        self._energies = _energy_cache(table)

    @classmethod
    def open(cls, path, target: str | None = None, **options) -> WrinkleHook:
        """A hook over the table file ``path`` (opened read-only in use; kept open by the hook).
        ``target``: an expression name the table does not hold is left to the weights (None)."""
        from faceedit.wrinkles.table import WrinkleTable

        table = WrinkleTable.open(path)
        if target is not None and target != NEUTRAL and target not in table.expressions():
            target = None
        return cls(table, target=target, **options)

    # -- table data, read once ----------------------------------------------------------------
    def _index(self, expression: str, persons: frozenset | None = None):
        from faceedit.wrinkles.match import FeatureIndex

        key = (expression, persons)
        idx = self._indices.get(key)
        if idx is None:
            full = self._indices.get((expression, None))
            if full is None:
                full = self._indices[(expression, None)] = FeatureIndex(self.table, expression)
            idx = full if persons is None else _restrict(full, persons)
            self._indices[key] = idx
        return idx

    def _layer(self, row: int, neutral: bool) -> np.ndarray:
        from faceedit.wrinkles.features import luminance

        key = (row, neutral)
        c = self._layers.get(key)
        if c is None:
            patch = self.table.neutral_patch(row) if neutral else self.table.patch(row)
            c = self._layers[key] = contrast(luminance(patch), LAYER_SIGMA)
        return c

    def presets(self, names) -> dict[str, np.ndarray]:
        if self._presets is None:
            self._presets = preset_vectors(names)
        return self._presets

    def _mask(self, region: str, model) -> np.ndarray:
        from faceedit.wrinkles.features import patch_mask

        key = ("mask", region)
        m = self._layers.get(key)
        if m is None:
            m = self._layers[key] = patch_mask(model, region)
        return m

    def _own_energy(self, patch: np.ndarray, region: str, model) -> float:
        from faceedit.wrinkles.features import wrinkle_energy

        return wrinkle_energy(patch, region, self._mask(region, model))

    def _energy(self, row: int, neutral: bool, model, region: str | None = None) -> float:
        """Masked wrinkle energy of a table row's patch (or neutral patch), cached for the table."""
        key = (id(model), row, neutral)
        e = self._energies.get(key)
        if e is None:
            patch = self.table.neutral_patch(row) if neutral else self.table.patch(row)
            e = self._energies[key] = self._own_energy(patch, region or self.table.row(row).region, model)
        return e

    def _rows_of(self, expression: str) -> list:
        key = ("rows", expression)
        rows = self._layers.get(key)
        if rows is None:
            rows = self._layers[key] = [r for r in self.table.rows(expression=expression, included=True)
                                        if r.person != self.exclude_person]
        return rows

    def predicted_change(self, expression: str, region: str, to_neutral: bool, model,
                         persons=None) -> float | None:
        """The median change of the region's wrinkle energy between ``expression`` and neutral
        (``to_neutral``: expression -> neutral, else neutral -> expression) over the table's people
        (``persons``: only those; default all but the excluded one), as a ratio or a difference
        (``change``) -> the number, None when no row has it."""
        kind = self.change["neutralize" if to_neutral else "synthesize"]
        key = ("change", expression, region, to_neutral, kind, None if persons is None else tuple(sorted(persons)))
        if key in self._layers:
            return self._layers[key]
        vals = []
        for r in self._rows_of(expression):
            if r.region != region or (persons is not None and r.person not in persons):
                continue
            e_x, e_n = self._energy(r.id, False, model, region), self._energy(r.id, True, model, region)
            a, b = (e_x, e_n) if to_neutral else (e_n, e_x)
            vals.append(b / max(a, 1e-9) if kind == "ratio" else b - a)
        out = self._layers[key] = float(np.median(vals)) if vals else None
        return out

    def goal_energy(self, e_own: float, expression: str, region: str, to_neutral: bool, amount: float, model,
                    persons=None) -> float | None:
        """The energy the region should get: ``e_own`` moved by ``amount`` x the predicted change
        (:meth:`predicted_change`), at least a tenth of ``e_own``; None when the table has no change
        for it."""
        ch = self.predicted_change(expression, region, to_neutral, model, persons)
        if ch is None:
            return None
        kind = self.change["neutralize" if to_neutral else "synthesize"]
        full = e_own * ch if kind == "ratio" else e_own + ch
        return max(e_own + float(amount) * (full - e_own), 0.1 * e_own)

    def _person_rows(self, person: str, expression: str, matched: dict) -> dict[str, int]:
        """{region: row id} of ``person``'s included rows of ``expression``: the matched ones, and for
        regions Eq. 6 did not weigh, the person's first row there."""
        out = {}
        for r in REGIONS:
            if r in matched:
                out[r] = matched[r]
                continue
            cand = self.table.rows(region=r, expression=expression, person=person, included=True)
            if cand:
                out[r] = cand[0].id
        return out

    def source_label(self, feats: dict) -> str:
        """The table expression whose included rows ``feats`` {region: (D,)} match best by Eq. 6."""
        from faceedit.wrinkles.match import match_person

        best, dist = NEUTRAL, np.inf
        for e in self.table.expressions():
            m = match_person(self._index(e), feats, self.weights, self.exclude_person)
            if m.person and m.distance < dist:
                best, dist = e, m.distance
        return best

    # -- the hook -------------------------------------------------------------------------------
    def __call__(self, texture, context: dict):
        with self._lock:
            return self._apply(texture, context)

    def _apply(self, texture, context: dict):
        from faceedit.wrinkles.features import cut_patch, patch_features
        from faceedit.wrinkles.match import match_persons

        t0 = time.perf_counter()
        model, atlas = context["model"], context["atlas"]
        tile = skin_tile_of(atlas)
        boxes = region_boxes(model)
        keep_out = keep_out_polygons(model)
        names = list(model.expression_names)
        expressions = set(self.table.expressions())
        presets = self.presets(names) if (self.source is None or self.target is None) else {}
        src_w = np.asarray(context.get("source_expression", np.zeros(len(names))), np.float64)
        tgt_w = np.asarray(context.get("expression", np.zeros(len(names))), np.float64)
        target = self.target or expression_label(tgt_w, presets, expressions)[0]
        image = texture.image
        feats0 = cut0 = None
        if self.source:
            source = self.source
        else:  # the photo's expression: the table expression whose rows its wrinkles match best (Eq. 6)
            cut0 = {r: cut_patch(image, boxes[r], tile) for r in REGIONS}
            feats0 = {r: patch_features(cut0[r], r) for r in REGIONS}
            source = self.source_label(feats0)
        use = WrinkleUse(source=source, target=target)

        def amount_of(name: str, w: np.ndarray) -> float | None:
            """Intensity of expression ``name`` in weights ``w`` (None: no preset of that name)."""
            vec = presets.get(name) if presets else None
            return None if vec is None else intensity(w, vec)

        def patches(img):
            return {r: cut_patch(img, boxes[r], tile) for r in REGIONS}

        def features(img, cut=None):
            cut = cut or patches(img)
            return {r: patch_features(cut[r], r) for r in REGIONS}

        def transfer(img, expression: str, rows: dict, own: dict, to_neutral: bool, amount: float,
                     peers: list[str]) -> tuple[np.ndarray, dict]:
            """Per region: the goal energy, then the donor row's layer (its neutral patch when
            ``to_neutral``) blended at the amount that reaches it -> (image, {region: (energy of the
            photo, goal, reached)} of the regions changed)."""
            done = {}
            task = "neutralize" if to_neutral else "synthesize"
            persons = frozenset(peers) if self.pool[task] == "peers" else None
            sigma = self.detail_sigma[task]
            for r, row in rows.items():
                if r not in self.regions[task]:
                    continue
                mask = self._mask(r, model)
                e_own = self._own_energy(own[r], r, model)
                goal = self.goal_energy(e_own, expression, r, to_neutral, amount, model, persons)
                # gate: the change must go the expression's way (fewer wrinkles toward neutral)
                if goal is None or (goal >= e_own if to_neutral else goal <= e_own):
                    continue
                layer = self._layer(row, neutral=to_neutral)
                alpha, beta, reached = plan_region(own[r], layer, mask, r, goal, self.mix if to_neutral else None, sigma)
                img = blend_mixed(img, boxes[r], tile, layer, alpha, beta, keep_out, self.poisson, sigma)
                done[r] = (float(e_own), float(goal), float(reached))
            return img, done

        # neutralization: remove the share of the photo's expression that the target drops
        if self.do_neutralize and source != NEUTRAL and source in expressions:
            a_src, a_tgt = amount_of(source, src_w), amount_of(source, tgt_w)
            if a_src is None or a_tgt is None or a_src <= 0:
                share = 0.0 if target == source else 1.0
            else:
                share = float(np.clip(1.0 - a_tgt / a_src, 0.0, 1.0))
            amount = self.strength * share
            if amount > 0:
                own = cut0 if cut0 is not None else patches(image)
                f0 = feats0 if feats0 is not None else features(image, own)
                found = match_persons(self._index(source), f0, self.weights, self.exclude_person, self.peers)
                m = found[0] if found else None
                if m is not None:
                    rows = self._person_rows(m.person, source, m.rows)
                    image, energy = transfer(image, source, rows, own, True, amount, [f.person for f in found])
                    use.neutralize = {"person": m.person, "rows": rows, "distance": m.distance, "amount": amount,
                                      "energy": energy}
        # synthesis: the target's wrinkles from the person whose neutral face is nearest
        if self.do_synthesize and target != NEUTRAL and target != source and target in expressions:
            a_t = amount_of(target, tgt_w)
            a = self.synthesis_strength * (1.0 if a_t is None else a_t)
            if a > 0:
                having = frozenset(r.person for r in self.table.rows(expression=target, included=True))
                own = patches(image)
                found = match_persons(self._index(NEUTRAL, having), features(image, own), self.weights,
                                      self.exclude_person, self.peers)
                m = found[0] if found else None
                if m is not None:
                    rows = self._person_rows(m.person, target, {})
                    image, energy = transfer(image, target, rows, own, False, a, [f.person for f in found])
                    use.synthesize = {"person": m.person, "rows": rows, "distance": m.distance, "amount": a,
                                      "energy": energy}
        use.ms = 1000.0 * (time.perf_counter() - t0)
        self.last = use
        return replace(texture, image=image) if image is not texture.image else texture


_ENERGIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_ENERGIES_LOCK = threading.Lock()


def _energy_cache(table) -> dict:
    """The energies of ``table``'s patches, shared by every hook on that open table."""
    with _ENERGIES_LOCK:
        try:
            return _ENERGIES.setdefault(table, {})
        except TypeError:  # not weak-referenceable: a hook's own cache
            return {}


def _restrict(index, persons: frozenset):
    from faceedit.wrinkles.match import FeatureIndex

    keep = {i: p for i, p in index.person_of.items() if p in persons}
    ids, F = {}, {}
    for r in REGIONS:
        mask = np.array([int(i) in keep for i in index.ids[r]], bool) if index.ids[r].size else np.zeros(0, bool)
        ids[r] = index.ids[r][mask]
        F[r] = index.F[r][mask] if mask.size else index.F[r]
    return FeatureIndex.from_arrays(index.expression, ids, F, keep)


__all__ = ["CHANGE", "DETAIL_SIGMA", "LAYER_SIGMA", "MIX", "NEUTRAL_BELOW", "POOL", "STRENGTH", "SYNTHESIS_STRENGTH", "WrinkleHook",
           "WrinkleUse", "blend_layer", "blend_mixed", "contrast", "layer_ratio", "plan_region",
           "expression_label", "intensity", "preset_vectors"]
