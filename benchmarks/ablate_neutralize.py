"""Why neutralization raises the recognition distance (issue 9's missed London target): tuning half only.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/ablate_neutralize.py --limit 16

Per even-numbered London person (1024 px, dlib HOG, one prediction, as ``bench_synthesize.py london``)
the smiling photo is neutralized as shipped and in variants; printed: each variant's dlib recognition
distance to the real neutral photo and its mouth error (``bench_synthesize.mouth_error``), means and
medians, against the smiling photo's own.  The variants change the neutralization's texture (through
``synthesize``'s ``texture_hook``: a log-luminance map ``m`` (tile,tile) multiplied into the atlas skin
tile as ``exp(m)``, all three channels) or its identity:

- ``oracle_*`` use the real neutral photo (what no user has; they bound what a texture or a geometry
  could give): the neutral photo unwrapped with its own fit into the same atlas, ``m`` = its log
  luminance minus the smiling photo's (both blurred by 1.5/256 of the tile, +10 grey levels):
  ``oracle_texture`` whole, ``_low`` / ``_high`` its part above / below a blur of 8/256 of the tile,
  ``_lower`` only the lower face without the mouth (jaw iBUG 2-14 and the nose base, the lips and
  0.15 eye width around them left out); ``oracle_identity`` neutralized on the neutral photo's fitted
  identity, ``_lips`` that identity only within ~1 cm of the lip landmarks;
- predictions from the smiling photo alone: ``flatten`` its own local log contrast (blur 1.5 minus
  blur 8, /256 of the tile) removed by 0.6 where the mesh moves 0.05-0.3 cm (eyes and lips kept out),
  ``flatten_folds`` by 0.7 in the two nasolabial wrinkle boxes (``wrinkles.regions``);
  ``relight`` the ratio of the model's shading after / before (2nd-order spherical harmonics lighting
  fitted robustly to the photo's texture on the fit's normals); ``regression`` leave-one-out over the
  other people of the half: per texel, the real neutral's high-pass ratio regressed on the smiling
  texture's high-pass contrast (sums smoothed by 4/256 of the tile), in the lower face.

``--groups`` picks the rows (default ``base``, the ones above; ``all`` for every group):

- ``regions``: where the oracle's gain lies, the real neutral's ``m`` only in ``oracle_folds`` the two
  nasolabial wrinkle boxes (``wrinkles.regions``, what the wrinkle table replaces), ``oracle_lower_nofolds``
  the lower face without them, ``oracle_eyeboxes`` the eye-corner and glabella boxes, ``oracle_lips`` the lips
  that ``lower_face_mask`` leaves out, ``oracle_lower_lips`` the two together, ``oracle_upper`` all the rest
  (above the nose base and around the jaw);
- ``flow``: whether the smile's texture is only misplaced in the atlas: the skin tile resampled along a dense
  optical flow (OpenCV DIS, on local-contrast-normalized luminance at 512 px) from the real neutral's
  unwrapped texture to the smiling one, ``oracle_flow`` everywhere, ``oracle_flow_lower`` times the lower-face
  mask; ``mean_flow`` / ``mean_flow_lower`` the leave-one-out mean flow of the other people of the half (a
  prediction: the model's systematic misregistration of a smile);
- ``consistency``: whether geometry and texture must agree: the real neutral's texture (``tex``) or its lower
  face only (``texlower``), or the smile's own (``geo``), each on the smile fit's identity with the neutral
  photo's fitted identity blended in ``+idlips`` within ~1 cm of the lip landmarks, ``+idwide`` within ~2.5 cm,
  ``+id`` everywhere; and ``flow``, the smile's texture moved by ``oracle_flow``'s optical flow (which aligns
  it with the real neutral's texture, unwrapped through the neutral fit's mesh) on each of those identities;
- ``partial``: the smile neutralized only near the lips (``lips15`` / ``lips25`` / ``lips35``: the smile fit's
  expression displacement kept beyond 1.5 / 2.5 / 3.5 cm of the lip landmarks, ramping in over 1 / 1 / 1.5 cm)
  or half everywhere (``half``), through the identity vertices;
- ``donor``: whether another person's neutral detail can stand in for the own: in the lower face with the lips,
  the smile's high-pass log luminance (finer than 8/256 of the tile) replaced by the real neutral's
  (``own_high``) or by each other person's of the half, one at a time: ``donor_mean`` over the donors,
  ``donor_best`` the best donor (an oracle choice, biased low by taking the minimum of 35), ``donor_nearest`` the
  donor whose smiling photo's recognition descriptor is nearest (35 syntheses per person);
- ``flatten``: ``flatten``'s settings varied (``flat_a1`` amount 1, ``flat_s16`` sigma 16, ``flat_a1_s16``,
  ``flat_d01`` 0.8 where the mesh moves 0.02-0.15 cm; ``low_a06`` / ``low_a1_s16`` over the whole lower-face
  mask instead of where the mesh moves).

Each summary entry gives the mean and median over the people, ``d_mean`` the mean paired difference to the
shipped neutralization and ``better`` how many people it lowers.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_synthesize as bench  # noqa: E402

LUMA = np.array([0.299, 0.587, 0.114], np.float32)
#: texture maps are compared at this skin-tile size (px); scales below are in its pixels
TILE = 256


def _blur(a: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    return cv2.GaussianBlur(np.ascontiguousarray(a, np.float32), (0, 0), sigma)


def _resize(a: np.ndarray, side: int) -> np.ndarray:
    import cv2

    return cv2.resize(np.ascontiguousarray(a, np.float32), (side, side), interpolation=cv2.INTER_AREA if side < a.shape[0] else cv2.INTER_LINEAR)


def log_lum(y: np.ndarray, sigma: float = 1.5) -> np.ndarray:
    """log(blur(luminance) + 10) of a (T,T) luminance map; ``sigma`` in px of a TILE px tile."""
    return np.log(_blur(y, sigma * y.shape[0] / TILE) + 10.0)


def high_pass(a: np.ndarray, sigma: float = 8.0) -> np.ndarray:
    return a - _blur(a, sigma * a.shape[0] / TILE)


def multiply_hook(m_tile: np.ndarray):
    """A texture hook multiplying the atlas skin tile by ``exp(m)`` (``m`` any square size, resized)."""
    from faceedit.wrinkles.regions import skin_tile_of

    def hook(base, ctx):
        t = skin_tile_of(ctx["atlas"])
        m = _resize(m_tile, t) if m_tile.shape[0] != t else m_tile
        out = base.image.copy()
        out[:t, :t] = np.clip(out[:t, :t].astype(np.float32) * np.exp(m)[:, :, None] + 0.5, 0, 255).astype(np.uint8)
        return dataclasses.replace(base, image=out)

    return hook


def _face_polygons(model, t: int) -> tuple[np.ndarray, np.ndarray]:
    """(t,t) uint8 masks in the skin tile: the lower face (jaw 2-14 and the nose base) and the lips (48-59)
    grown by 0.15 eye width."""
    import cv2

    from faceedit.wrinkles.regions import landmark_uvs

    p = landmark_uvs(model)
    px = np.stack([p[:, 0] * t - 0.5, (1.0 - p[:, 1]) * t - 0.5], 1)
    m = np.zeros((t, t), np.uint8)
    cv2.fillPoly(m, [np.round(np.concatenate([px[2:15], px[[35, 33, 31]]])).astype(np.int32)], 1)
    lips = np.zeros((t, t), np.uint8)
    cv2.fillPoly(lips, [np.round(px[48:60]).astype(np.int32)], 1)
    grow = max(1, int(0.15 * np.linalg.norm(px[39] - px[36])))
    return m, cv2.dilate(lips, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8))


def lower_face_mask(model, t: int) -> np.ndarray:
    """(t,t) float32: the lower face in the skin tile (jaw 2-14 and the nose base) without the lips
    (grown by 0.15 eye width), feathered by 2 % of the tile."""
    m, lips = _face_polygons(model, t)
    m[lips > 0] = 0
    return _blur(m.astype(np.float32), 0.02 * t)


def lips_mask(model, t: int) -> np.ndarray:
    """(t,t) float32: the lips grown by 0.15 eye width (what ``lower_face_mask`` leaves out), feathered alike."""
    return _blur(_face_polygons(model, t)[1].astype(np.float32), 0.02 * t)


def _texel_values(layout, per_vertex: np.ndarray) -> np.ndarray:
    b = layout.texel_bary.astype(np.float64)
    v = per_vertex[layout.texel_corners]
    return (v * (b[:, :, None] if v.ndim == 3 else b)).sum(1)


def _skin_geometry(model, fit, expression_after: np.ndarray, atlas):
    """Texel rows/cols of the skin tile and the model before (the fit) / after (the synthesis's kept weights)."""
    from faceedit.expression.synthesize import kept_expression

    lay = atlas.part("skin").layout
    before = model.vertices(fit.identity, np.asarray(fit.expression, np.float64))
    after = model.vertices(fit.identity, kept_expression(model, fit, expression_after))
    w = lay.shape[1]
    return lay, lay.texel_index // w, lay.texel_index % w, before, after


def _keep_out(model, t: int) -> np.ndarray:
    """(t,t) float32: 0 inside the eye openings and the lips (``regions.keep_out_polygons``) grown by 2 %
    of the tile, rising to 1 over as much again."""
    import cv2

    from faceedit.wrinkles.regions import keep_out_polygons

    block = np.zeros((t, t), np.uint8)
    for poly in keep_out_polygons(model):
        pts = np.stack([poly[:, 0] * t - 0.5, (1.0 - poly[:, 1]) * t - 0.5], 1)
        cv2.fillPoly(block, [np.round(pts * 4).astype(np.int32)], 1, shift=2)
    dist = cv2.distanceTransform(1 - block, cv2.DIST_L2, 3)
    grow = max(1.0, 0.02 * t)
    return np.clip((dist - grow) / grow, 0, 1).astype(np.float32)


#: the two nasolabial wrinkle regions (``wrinkles.regions``)
FOLDS = ("nasolabial_left", "nasolabial_right")


def box_weight(model, t: int, names) -> np.ndarray:
    """(t,t) float32: the feathered masks of the wrinkle regions ``names`` (``regions.region_mask``), their maximum."""
    from faceedit.wrinkles.regions import region_boxes, region_mask

    weight = np.zeros((t, t), np.float32)
    boxes = region_boxes(model)
    for name in names:
        wgt, (y0, y1, x0, x1) = region_mask(boxes[name], (t, t), t)
        weight[y0:y1, x0:x1] = np.maximum(weight[y0:y1, x0:x1], wgt)
    return weight


def flatten_lower_hook(amount: float, sigma: float):
    """The smiling texture's local log contrast (finer than ``sigma``) removed by ``amount`` over the whole
    lower-face mask (``lower_face_mask``), eyes and lips kept out."""
    from faceedit.wrinkles.regions import skin_tile_of

    def hook(base, ctx):
        model = ctx["model"]
        t = skin_tile_of(ctx["atlas"])
        y = base.image[:t, :t].astype(np.float32) @ LUMA
        return multiply_hook(-amount * high_pass(log_lum(y), sigma) * lower_face_mask(model, t) * _keep_out(model, t))(base, ctx)

    return hook


#: the tile size (px) optical flow is computed at
FLOW_TILE = 512


def _contrast_u8(y: np.ndarray) -> np.ndarray:
    """(t,t) uint8: the local log contrast of a luminance map (finer than 12/256 of the tile), divided by its
    local RMS, for an optical flow that ignores shading."""
    sigma = 12.0 * y.shape[0] / TILE
    lum = log_lum(y, 1.0)
    h = lum - _blur(lum, sigma)
    return np.clip(128 + 60 * h / (np.sqrt(_blur(h * h, sigma)) + 0.02), 0, 255).astype(np.uint8)


def texture_flow(y_to: np.ndarray, y_from: np.ndarray) -> np.ndarray:
    """(FLOW_TILE,FLOW_TILE,2) px at FLOW_TILE: the dense flow ``f`` with ``y_to(p) ~ y_from(p + f)`` between two
    (t,t) luminance tiles (OpenCV DIS, medium preset)."""
    import cv2

    a, b = (cv2.resize(_contrast_u8(y), (FLOW_TILE, FLOW_TILE), interpolation=cv2.INTER_AREA) for y in (y_to, y_from))
    return cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)


def loo_mean_flow(flows: dict, person: str, sigma: float = 6.0) -> np.ndarray:
    """The mean of the other people's flows (weighted by where both textures were seen), blurred by ``sigma`` px."""
    sw = np.zeros((FLOW_TILE, FLOW_TILE), np.float32)
    sf = np.zeros((FLOW_TILE, FLOW_TILE, 2), np.float32)
    for q, (f, seen) in flows.items():
        if q != person:
            sw += seen
            sf += f * seen[:, :, None]
    mean = sf / np.maximum(sw, 1e-3)[:, :, None]
    return np.stack([_blur(mean[:, :, i], sigma) for i in range(2)], -1)


def warp_hook(flow: np.ndarray, weight: np.ndarray | None = None):
    """A texture hook resampling the atlas skin tile (colour and confidence) along ``flow``
    (FLOW_TILE,FLOW_TILE,2) px at FLOW_TILE, times ``weight`` (FLOW_TILE,FLOW_TILE) when given."""
    import cv2

    from faceedit.wrinkles.regions import skin_tile_of

    def hook(base, ctx):
        t = skin_tile_of(ctx["atlas"])
        f = flow if weight is None else flow * weight[:, :, None]
        f = cv2.resize(np.ascontiguousarray(f), (t, t), interpolation=cv2.INTER_LINEAR) * (t / FLOW_TILE)
        gx, gy = np.meshgrid(np.arange(t, dtype=np.float32), np.arange(t, dtype=np.float32))
        mx, my = gx + f[:, :, 0], gy + f[:, :, 1]
        out, conf = base.image.copy(), base.confidence.copy()
        out[:t, :t] = cv2.remap(np.ascontiguousarray(base.image[:t, :t]), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        conf[:t, :t] = cv2.remap(np.ascontiguousarray(base.confidence[:t, :t]), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        return dataclasses.replace(base, image=out, confidence=conf)

    return hook


def flatten_hook(amount: float = 0.6, d0: float = 0.05, d1: float = 0.3, sigma: float = 8.0, where: str = "moved"):
    """The smiling texture's own local log contrast (finer than ``sigma``) removed by ``amount`` where the
    mesh moves d0..d1 cm (``where="folds"``: in the two nasolabial boxes instead), eyes and lips kept out."""
    from faceedit.wrinkles.regions import skin_tile_of

    def hook(base, ctx):
        model = ctx["model"]
        t = skin_tile_of(ctx["atlas"])
        if where == "folds":  # only the nasolabial boxes (wrinkles.regions)
            weight = box_weight(model, t, FOLDS)
        else:
            lay, ys, xs, before, after = _skin_geometry(model, ctx["fit"], ctx["expression"], ctx["atlas"])
            moved = np.zeros((t, t), np.float32)
            moved[ys, xs] = _texel_values(lay, np.linalg.norm(after - before, axis=1))
            weight = _blur(np.clip((moved - d0) / (d1 - d0), 0, 1), 4.0 * t / TILE)
        y = base.image[:t, :t].astype(np.float32) @ LUMA
        return multiply_hook(-amount * high_pass(log_lum(y), sigma) * weight * _keep_out(model, t))(base, ctx)

    return hook


def _sh(n: np.ndarray) -> np.ndarray:
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    return np.stack([np.ones_like(x), x, y, z, x * y, x * z, y * z, x * x - y * y, 3 * z * z - 1], 1)


def relight_hook(lo: float = 0.6, hi: float = 1.6):
    """The ratio of the model's Lambertian shading after / before, under 2nd-order SH lighting fitted
    (robustly, Huber-like reweighting) to the photo's texture on the fit's normals."""
    from faceedit.render.texture import vertex_normals

    def hook(base, ctx):
        model, fit, atlas = ctx["model"], ctx["fit"], ctx["atlas"]
        lay, ys, xs, before, after = _skin_geometry(model, fit, ctx["expression"], atlas)
        tri = np.asarray(model.triangles, np.int64)
        rot = np.asarray(fit.pose.rotation, np.float64)

        def normals(v):
            n = _texel_values(lay, vertex_normals(v, tri).astype(np.float64) @ rot.T)
            return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)

        h_before, h_after = _sh(normals(before)), _sh(normals(after))
        y = base.image[ys, xs].astype(np.float64) @ LUMA
        seen = (base.confidence[ys, xs] > 0.5) & (y > 20)
        w = seen.astype(np.float64)
        for _ in range(4):
            sw = np.sqrt(w[seen])[:, None]
            light, *_ = np.linalg.lstsq(h_before[seen] * sw, y[seen] * sw[:, 0], rcond=None)
            r = y - h_before @ light
            s = 1.4826 * np.median(np.abs(r[seen])) + 1e-6
            w = seen / np.maximum(1.0, np.abs(r) / (2.0 * s))
        ratio = np.clip(np.maximum(h_after @ light, 1.0) / np.maximum(h_before @ light, 1.0), lo, hi)
        t = lay.shape[0]
        m = np.zeros((t, t), np.float32)
        m[ys, xs] = np.log(ratio)
        return multiply_hook(m)(base, ctx)

    return hook


def regression_map(maps: dict, person: str, sigma: float = 4.0) -> np.ndarray:
    """Leave-one-out per texel: the real neutral's high-pass log ratio ``y`` ~ ``a + b * c`` on the smiling
    texture's high-pass contrast ``c``, weighted sums over the other people smoothed by ``sigma``; the
    prediction (TILE,TILE) for ``person``."""
    sums = np.zeros((4, TILE, TILE), np.float32)  # w, w c, w c c, w c y ... (a from w y)
    swy = np.zeros((TILE, TILE), np.float32)
    for q, mp in maps.items():
        if q == person:
            continue
        c, y, w = mp["c"], mp["y"], mp["w"]
        sums += np.stack([w, w * c, w * c * c, w * c * y])
        swy += w * y
    s_w, s_c, s_cc, s_cy = (_blur(s, sigma) for s in sums)
    s_y = _blur(swy, sigma)
    n = np.maximum(s_w, 1e-3)
    mc, my = s_c / n, s_y / n
    b = (s_cy / n - mc * my) / np.maximum(s_cc / n - mc * mc, 1e-6)
    a = my - b * mc
    return a + b * maps[person]["c"]


GROUPS = ("base", "regions", "flow", "consistency", "partial", "donor", "flatten")


def _hooks(groups, model, pid: str, ratio: np.ndarray, lower: np.ndarray, texture_maps: dict, flows: dict) -> dict:
    """The texture-hook variants of the chosen groups for one person (``ratio`` the oracle's log ratio (t,t),
    ``lower`` its ``lower_face_mask``)."""
    import cv2

    from faceedit.wrinkles.regions import region_boxes

    t = ratio.shape[0]
    hooks = {}
    if "base" in groups:
        low = _blur(ratio, 8.0 * t / TILE)
        hooks.update({"oracle_texture": multiply_hook(ratio), "oracle_texture_low": multiply_hook(low),
                      "oracle_texture_high": multiply_hook(ratio - low), "oracle_texture_lower": multiply_hook(ratio * lower),
                      "flatten": flatten_hook(), "flatten_folds": flatten_hook(0.7, where="folds"), "relight": relight_hook(),
                      "regression": multiply_hook(regression_map(texture_maps, pid) * _resize(lower, TILE))})
    if "regions" in groups:
        folds = box_weight(model, t, FOLDS)
        eyes = box_weight(model, t, [n for n in region_boxes(model) if n not in FOLDS])
        hooks.update({"oracle_folds": multiply_hook(ratio * folds), "oracle_lower_nofolds": multiply_hook(ratio * lower * (1 - folds)),
                      "oracle_eyeboxes": multiply_hook(ratio * eyes)})
        lips = lips_mask(model, t)
        hooks.update({"oracle_lips": multiply_hook(ratio * lips), "oracle_lower_lips": multiply_hook(ratio * np.clip(lower + lips, 0, 1)),
                      "oracle_upper": multiply_hook(ratio * np.clip(1 - lower - lips, 0, 1))})
    if "flow" in groups:
        lower_f = cv2.resize(lower, (FLOW_TILE, FLOW_TILE), interpolation=cv2.INTER_AREA)
        mean = loo_mean_flow(flows, pid)
        hooks.update({"oracle_flow": warp_hook(flows[pid][0]), "oracle_flow_lower": warp_hook(flows[pid][0], lower_f),
                      "mean_flow": warp_hook(mean), "mean_flow_lower": warp_hook(mean, lower_f)})
    if "flatten" in groups:
        hooks.update({"flat_a1": flatten_hook(1.0), "flat_s16": flatten_hook(0.6, sigma=16.0),
                      "flat_a1_s16": flatten_hook(1.0, sigma=16.0), "flat_d01": flatten_hook(0.8, d0=0.02, d1=0.15),
                      "low_a06": flatten_lower_hook(0.6, 8.0), "low_a1_s16": flatten_lower_hook(1.0, 16.0)})
    return hooks


@contextlib.contextmanager
def _identity(cache, v_id: np.ndarray):
    """``cache``'s identity vertices set to ``v_id`` (N,3) cm for the block (so zero weights neutralize onto it),
    restored after."""
    own = cache.v_id
    cache.v_id = v_id
    try:
        yield
    finally:
        cache.v_id = own


def _lip_distance(model, own: np.ndarray) -> np.ndarray:
    """(N,) cm: each vertex's distance to the nearest lip landmark vertex (iBUG 48-67) on ``own`` (N,3) cm."""
    lips = np.asarray(model.landmark_vertices, np.int64)[48:68]
    return np.min(np.linalg.norm(own[:, None, :] - own[lips][None], axis=2), axis=1)


def partial_identities(model, own: np.ndarray, s_fit) -> dict:
    """Identity vertices (N,3) cm that keep part of the smile fit's expression displacement, so that zero weights
    neutralize only near the lips (``lips15`` / ``lips25`` / ``lips35``) or half everywhere (``half``)."""
    e = np.asarray(s_fit.expression, np.float64)
    disp = (model.vertices(s_fit.identity, e) - model.vertices(s_fit.identity, None)).astype(own.dtype)
    near = _lip_distance(model, own)
    out = {}
    for name, (far, ramp) in (("lips15", (1.5, 1.0)), ("lips25", (2.5, 1.0)), ("lips35", (3.5, 1.5))):
        w = np.clip((far - near) / ramp, 0, 1)[:, None].astype(own.dtype)
        out[name] = own + (1 - w) * disp
    out["half"] = own + 0.5 * disp
    return out


def oracle_identities(model, own: np.ndarray, n_fit) -> dict:
    """The neutralization's identity vertices (N,3) cm: ``""`` the smile fit's own, ``+idlips`` / ``+idwide`` /
    ``+id`` with the neutral photo's fitted identity blended in within 1-1.5 / 2-3 cm of the lip landmarks
    (distances on ``own``) / everywhere."""
    v_n = model.vertices(n_fit.identity, None).astype(own.dtype)
    near = _lip_distance(model, own)
    out = {"": own}
    for key, (far, ramp) in (("+idlips", (1.5, 0.5)), ("+idwide", (3.0, 1.0))):
        w = np.clip((far - near) / ramp, 0, 1)[:, None].astype(own.dtype)
        out[key] = own + w * (v_n - own)
    out["+id"] = v_n
    return out


def donor_rows(model, people: dict, maps: dict, pid: str, base, variants: int) -> dict:
    """``donor`` group: the distances (to the real neutral) of ``pid``'s neutralization with its lower face's and
    lips' high-pass detail replaced by its own real neutral's and by each other person's (``people`` as
    ``bench._half_fits``; ``maps`` with ``c`` the smile's and ``hn`` the neutral's high-pass, ``lower_lips``)."""
    from faceedit.expression.synthesize import synthesize

    s_rgb, s_meas, n_meas, s_fit, _ = people[pid]
    zero = np.zeros(model.n_expression)
    mine = maps[pid]

    def distance(hn: np.ndarray) -> float:
        hook = multiply_hook((hn - mine["c"]) * mine["lower_lips"])
        m = bench._measure(synthesize(s_rgb, model, s_fit, zero, cache=base.cache, texture_hook=hook).image, variants)
        return float("nan") if m is None else float(np.linalg.norm(m[1] - n_meas[1]))

    row = {"own_high": distance(mine["hn"])}
    donors = {q: distance(maps[q]["hn"]) for q in people if q != pid}
    if donors:
        nearest = min(donors, key=lambda q: float(np.linalg.norm(people[q][1][1] - s_meas[1])))
        values = np.array(list(donors.values()), float)
        row.update(donor_mean=float(np.nanmean(values)), donor_best=float(np.nanmin(values)), donor_nearest=donors[nearest])
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    bench._tuning_args(ap)
    ap.add_argument("--json", help="write the rows and summary here")
    ap.add_argument("--groups", default="base", help="comma-separated row groups: " + ", ".join(GROUPS) + " or all")
    args = ap.parse_args(argv)
    groups = GROUPS if args.groups == "all" else tuple(g.strip() for g in args.groups.split(","))
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        print(f"unknown --groups {', '.join(unknown)}: choose from {', '.join(GROUPS)} or all", file=sys.stderr)
        return 2
    model = bench._tuning_model(args, "ablate_neutralize")
    if model is None:
        return 2
    from faceedit.expression.synthesize import build_texture, synthesize
    from faceedit.wrinkles.regions import skin_tile_of

    people = bench._half_fits(model, "even", args.limit, args.side, args.variants)
    zero = np.zeros(model.n_expression)
    texture_maps, work, flows = {}, {}, {}
    for pid, (s_rgb, s_meas, n_meas, s_fit, n_fit) in people.items():
        base = synthesize(s_rgb, model, s_fit, zero)
        parts = base.cache.parts
        t = skin_tile_of(parts.atlas)
        n_rgb = bench._load(bench.LONDON / f"{pid}_neutral.jpg", args.side)
        neutral, _ = build_texture(n_rgb, model, n_fit, model.vertices(n_fit.identity, np.asarray(n_fit.expression, np.float64)), parts)
        y_s = base.cache.texture.image[:t, :t].astype(np.float32) @ LUMA
        y_n = neutral.image[:t, :t].astype(np.float32) @ LUMA
        seen = ((base.cache.texture.confidence[:t, :t] > 0.5) & (neutral.confidence[:t, :t] > 0.5)).astype(np.float32)
        ratio = log_lum(y_n) - log_lum(y_s)
        lower = lower_face_mask(model, t)
        work[pid] = (base, ratio, lower)
        texture_maps[pid] = {"c": _resize(high_pass(log_lum(y_s)), TILE), "y": _resize(high_pass(ratio), TILE), "w": _resize(seen, TILE)}
        if "flow" in groups or "consistency" in groups:
            flows[pid] = (texture_flow(y_n, y_s), _resize(seen, FLOW_TILE))
        if "donor" in groups:
            texture_maps[pid]["hn"] = _resize(high_pass(log_lum(y_n)), TILE)
            texture_maps[pid]["lower_lips"] = _resize(np.clip(lower + lips_mask(model, t), 0, 1), TILE)
    rows = []
    for pid, (s_rgb, s_meas, n_meas, s_fit, n_fit) in people.items():
        base, ratio, lower = work[pid]
        images = {"smiling": s_rgb, "neutralized": base.image}
        for name, hook in _hooks(groups, model, pid, ratio, lower, texture_maps, flows).items():
            images[name] = synthesize(s_rgb, model, s_fit, zero, cache=base.cache, texture_hook=hook).image
        on_identity = []  # (image name, identity vertices, texture hook or None)
        if "partial" in groups:
            on_identity += [(name, v_id, None) for name, v_id in partial_identities(model, base.cache.v_id, s_fit).items()]
        if "base" in groups or "consistency" in groups:
            identities = oracle_identities(model, base.cache.v_id, n_fit)
            if "base" in groups:
                on_identity += [("oracle_identity", identities["+id"], None), ("oracle_identity_lips", identities["+idlips"], None)]
            if "consistency" in groups:
                textures = {"tex": multiply_hook(ratio), "texlower": multiply_hook(ratio * lower), "geo": None,
                            "flow": warp_hook(flows[pid][0])}
                on_identity += [(name + key, v_id, hook) for key, v_id in identities.items() for name, hook in textures.items()
                                if key or hook is not None]  # geo on the own identity is the shipped row
        for name, v_id, hook in on_identity:
            with _identity(base.cache, v_id):
                images[name] = synthesize(s_rgb, model, s_fit, zero, cache=base.cache, texture_hook=hook).image
        row = {"person": pid}
        for name, img in images.items():
            m = bench._measure(img, args.variants)
            row[name] = float("nan") if m is None else float(np.linalg.norm(m[1] - n_meas[1]))
            row[name + "_mouth"] = float("nan") if m is None else bench.mouth_error(m[0], n_meas[0])
        if "donor" in groups:
            row.update(donor_rows(model, people, texture_maps, pid, base, args.variants))
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    if not rows:
        print("no person of the half has a face found in both photos", file=sys.stderr)
        return 1
    summary = {"people": len(rows)}
    for k in rows[0]:
        if k != "person":
            v = np.array([r[k] for r in rows], float)
            ref = np.array([r["neutralized_mouth" if k.endswith("_mouth") else "neutralized"] for r in rows], float)
            summary[k] = {"mean": round(float(np.nanmean(v)), 4), "median": round(float(np.nanmedian(v)), 4),
                          "d_mean": round(float(np.nanmean(v - ref)), 4), "better": int(np.sum(v < ref))}
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
