"""Wrinkle neutralization and synthesis (Hong et al. 2020, Sec. 2.2.2) as a ``texture_hook`` of
:func:`faceedit.expression.synthesize.synthesize`: they change the filled atlas texture (UV space),
so the renderer warps them to the output geometry like the rest of the skin.

No Qt.  Per region, the *wrinkle layer* is the luminance contrast Y / (local mean of Y) - 1
(:func:`contrast`: the same high-pass detail the features see, without the skin colour).  A
region's new texture is the photo's texture with its contrast moved toward the layer of a
table patch, ``T * (1 + c_new) / (1 + c_own)`` with ``c_new = sqrt(1 - a) c_own + sqrt(a) c_patch``
(the wrinkle energy moves linearly with ``a``) and ``a`` the blend amount times the region's soft
mask (zero in the eye openings and lips), and then
Poisson-blended into the texture (:func:`faceedit.render.poisson.poisson_blend`), so skin tone and
lighting stay the photo's and no seam shows.

- **Neutralization** (the photo's expression -> less of it): the photo's patches are matched
  (Eq. 6, :mod:`faceedit.wrinkles.match`) against the rows of the photo's expression; the matched
  person's *neutral* patches give the layer; amount = the share of the photo's expression the
  target drops (1 for a full neutralization).
- **Synthesis** (-> another expression): the (neutralized) face is matched against the neutral rows
  of the people who have the target expression; that person's target patches give the layer; amount
  = the target's intensity (its weights projected on the expression's preset, in [0, 1]).

The expressions are named by the table's vocabulary: the photo's expression is given
(``source=``) or the table expression whose rows its patches match best (Eq. 6 distance; the fitted
weights of a real smile are often too weak to tell); the target is given (``target=``) or read from
the target weights (:func:`expression_label`: the preset they are most of; neutral below
``NEUTRAL_BELOW``).
"""

from __future__ import annotations

import threading
import time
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
#: bounds of the donor layer's gain when it is scaled to the photo's skin (``scale_to_skin``)
GAIN = (0.5, 2.0)
#: how many of Eq. 6's nearest people give the median wrinkle-energy change the layer is scaled to
PEERS = 5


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


def blend_layer(image: np.ndarray, box, tile: int, layer: np.ndarray, amount: float,
                keep_out=None, poisson: bool = True) -> np.ndarray:
    """Move the wrinkle layer of ``image``'s region ``box`` (atlas image (H,W,3) uint8, skin tile
    ``tile`` px) toward ``layer`` (the patch's contrast, (h,w) float32 at ``PATCH_SIZE``) by
    ``amount`` in [0, 1] -> the new atlas image (H,W,3) uint8 (a copy; outside the box unchanged)."""
    import cv2

    from faceedit.render.poisson import poisson_blend
    from faceedit.wrinkles.features import luminance, patch_to_texture

    out = np.array(image, copy=True)
    if amount <= 0:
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
    c_own = contrast(luminance(win), LAYER_SIGMA * float(m[0, 0]))
    a = np.clip(np.float32(amount) * wgt, 0.0, 1.0)
    # energy-preserving mix: for layers that are not correlated, the result's wrinkle energy goes
    # linearly from the photo's (a = 0) to the patch's (a = 1); a plain linear mix would dip between
    c_new = np.sqrt(1.0 - a) * c_own + np.sqrt(a) * c_patch
    ratio = np.clip((1.0 + c_new) / np.maximum(1.0 + c_own, 0.05), RATIO[0], RATIO[1])
    guide = win * ratio[:, :, None]
    if poisson:
        region = wgt > 0.02
        guide = poisson_blend(win, guide, region)
    out[y0:y1, x0:x1] = np.clip(guide + 0.5, 0, 255).astype(np.uint8)
    return out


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
    :func:`expression_label`); ``weights``: Eq. 6's lambda (default ``match.LAMBDA``); ``strength``
    scales both amounts (``synthesis_strength``, when given, the synthesis one); ``scale_to_skin``:
    scale the donor's layer so its wrinkle energy (masked) is the photo's times the median change
    between the two expressions among Eq. 6's ``PEERS`` nearest people (the change is carried over,
    not the donor's absolute wrinkle depth; gain within ``GAIN``); ``neutralize`` / ``synthesize``: turn either step off; ``exclude_person``:
    leave that person's rows out (leave-one-out evaluation).  ``last`` is the :class:`WrinkleUse` of
    the latest call (the rows used)."""

    def __init__(self, table, *, source: str | None = None, target: str | None = None,
                 weights: dict[str, float] | None = None, strength: float = 1.0, neutralize: bool = True,
                 synthesize: bool = True, exclude_person: str | None = None, poisson: bool = True,
                 scale_to_skin: bool = True, synthesis_strength: float | None = None):
        self.table = table
        self.source, self.target = source, target
        self.weights, self.strength = weights, float(strength)
        self.synthesis_strength = float(strength if synthesis_strength is None else synthesis_strength)
        self.do_neutralize, self.do_synthesize = neutralize, synthesize
        self.exclude_person = exclude_person
        self.poisson = poisson
        self.scale_to_skin = scale_to_skin
        self.last = WrinkleUse()
        self._lock = threading.Lock()
        self._indices: dict = {}
        self._presets: dict | None = None
        self._layers: dict = {}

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

    def _energy(self, row: int, neutral: bool, model) -> float:
        """Masked wrinkle energy of a table row's patch (or neutral patch), cached."""
        key = ("energy", row, neutral)
        e = self._layers.get(key)
        if e is None:
            patch = self.table.neutral_patch(row) if neutral else self.table.patch(row)
            e = self._layers[key] = self._own_energy(patch, self.table.row(row).region, model)
        return e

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

        def transfer(img, rows: dict, own: dict, neutral_layer: bool, amount: float, peers: list[dict]):
            """Blend each region's donor layer, scaled to this face's skin (see ``scale_to_skin``)."""
            for r, row in rows.items():
                layer = self._layer(row, neutral=neutral_layer)
                if self.scale_to_skin:
                    # the donor's layer of the other expression at the energy this face should have
                    # there: its own energy times the median change (other / photo's expression)
                    # of the nearest people (``peers``: their rows), robust to one donor's extremes
                    ratios = [self._energy(p[r], neutral_layer, model) / max(self._energy(p[r], not neutral_layer, model), 1e-6)
                              for p in peers if r in p]
                    e_goal = self._own_energy(own[r], r, model) * float(np.median(ratios))
                    e_layer = self._energy(row, neutral_layer, model)
                    layer = layer * float(np.clip(np.sqrt(e_goal / max(e_layer, 1e-6)), GAIN[0], GAIN[1]))
                img = blend_layer(img, boxes[r], tile, layer, amount, keep_out, self.poisson)
            return img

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
                found = match_persons(self._index(source), f0, self.weights, self.exclude_person, PEERS)
                m = found[0] if found else None
                if m is not None:
                    rows = self._person_rows(m.person, source, m.rows)
                    peers = [self._person_rows(f.person, source, f.rows) for f in found]
                    image = transfer(image, rows, own, True, amount, peers)
                    use.neutralize = {"person": m.person, "rows": rows, "distance": m.distance, "amount": amount}
        # synthesis: the target's wrinkles from the person whose neutral face is nearest
        if self.do_synthesize and target != NEUTRAL and target != source and target in expressions:
            a_t = amount_of(target, tgt_w)
            a = self.synthesis_strength * (1.0 if a_t is None else a_t)
            if a > 0:
                having = frozenset(r.person for r in self.table.rows(expression=target, included=True))
                own = patches(image)
                found = match_persons(self._index(NEUTRAL, having), features(image, own), self.weights,
                                      self.exclude_person, PEERS)
                m = found[0] if found else None
                if m is not None:
                    rows = self._person_rows(m.person, target, {})
                    # the peers' rows of the target expression (their neutral patch is on each row)
                    peers = [self._person_rows(f.person, target, {}) for f in found]
                    image = transfer(image, rows, own, False, a, peers)
                    use.synthesize = {"person": m.person, "rows": rows, "distance": m.distance, "amount": a}
        use.ms = 1000.0 * (time.perf_counter() - t0)
        self.last = use
        return replace(texture, image=image) if image is not texture.image else texture


def _restrict(index, persons: frozenset):
    from faceedit.wrinkles.match import FeatureIndex

    keep = {i: p for i, p in index.person_of.items() if p in persons}
    ids, F = {}, {}
    for r in REGIONS:
        mask = np.array([int(i) in keep for i in index.ids[r]], bool) if index.ids[r].size else np.zeros(0, bool)
        ids[r] = index.ids[r][mask]
        F[r] = index.F[r][mask] if mask.size else index.F[r]
    return FeatureIndex.from_arrays(index.expression, ids, F, keep)


__all__ = ["LAYER_SIGMA", "NEUTRAL_BELOW", "WrinkleHook", "WrinkleUse", "blend_layer", "contrast",
           "expression_label", "intensity", "preset_vectors"]
