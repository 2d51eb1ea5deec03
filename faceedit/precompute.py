"""Start-up caches: what the fitter and the texture projection derive from a face model once.

Two things cost time at every start when computed: the fitter's contour candidates
(``faceedit.fit.contour.contour_candidates``, ~0.5 s) and the skin's UV texture layout
(``faceedit.render.texture.TextureLayout``, ~0.2 s).  Both depend only on the model and on a
few constants, so ``faceedit model install`` stores them in the compiled model file
(``faceedit.model.store``, format version 2) and a start only reads them back.

``CACHES_VERSION`` and the parameters (``caches_spec()``) say what the stored arrays were built
with; when they differ from this code's (a newer FaceEdit changed a constant) or the file has
none (format version 1), the caches are *stale*: they are computed at start-up as before and
``refresh_model_file`` writes them into the file (atomically) so the next start is fast.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from faceedit.model.store import CACHES_KEY, PATH_KEY

#: bump when the meaning of a stored array changes
CACHES_VERSION = 1
#: the skin texture: UV tiles ``TEXTURE_FIRST_TILE`` .. + ``TEXTURE_TILES`` side by side, each this many px
TEXTURE_TILE = 512
TEXTURE_FIRST_TILE = 0
TEXTURE_TILES = 2
_LAYOUT_KEY = "precompute.skin_layout"


def skin_triangles(model) -> np.ndarray:
    """Rows of ``model.triangles`` whose corners are all skin (face + head_neck masks) -> (F,) int."""
    m = model.vertex_masks
    skin = m["face"] | m["head_neck"]
    return np.flatnonzero(skin[model.triangles].all(1))


def caches_spec() -> dict:
    """What this code's caches are built with (JSON-safe); compared with a file's to find stale ones."""
    from faceedit.fit.solver import candidate_args

    return {"version": CACHES_VERSION, "candidates": list(candidate_args()),
            "texture": [TEXTURE_FIRST_TILE, TEXTURE_TILES, TEXTURE_TILE]}


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def stored_caches(model) -> dict | None:
    """The model's stored cache arrays when they are current, else None (none, or stale)."""
    stored = model._cache.get(CACHES_KEY)
    if stored is None:
        return None
    meta, arrays = stored
    spec = caches_spec()
    if not all(_same(meta.get(k), v) for k, v in spec.items()):
        return None
    return arrays


def caches_state(model) -> str:
    """"stored" (current caches in the file), "stale" (built by another version), or "missing"."""
    if model._cache.get(CACHES_KEY) is None:
        return "missing"
    return "stored" if stored_caches(model) is not None else "stale"


def build_caches(model) -> tuple[dict, dict]:
    """Compute the caches -> ``(meta, {name: array})`` for ``store.save_model(..., caches=)``."""
    from faceedit.fit.solver import candidate_args
    from faceedit.fit import contour as C

    cand = C.contour_candidates(model, *candidate_args())
    layout = model._cache.get(_LAYOUT_KEY) or _build_layout(model)
    arrays = {
        "candidate_ids": cand.ids.astype(np.int32),
        "candidate_stencil_ids": cand.stencil_ids.astype(np.int32),
        "candidate_stencil_triangles": cand.stencil_triangles.astype(np.int32),
        "texture_triangle_rows": layout_rows(model, layout).astype(np.int32),
        "texture_texel_index": layout.texel_index.astype(np.int32),
        "texture_texel_triangle": layout.texel_triangle.astype(np.int32),
        "texture_texel_bary": layout.texel_bary.astype(np.float32),
    }
    model._cache[_LAYOUT_KEY] = layout
    return caches_spec(), arrays


def layout_rows(model, layout) -> np.ndarray:
    """The rows of ``model.triangles`` that ``layout.triangles`` are, in its order (F,)."""
    skin = skin_triangles(model)
    tris = model.triangles[skin]
    tile = np.floor(np.asarray(model.uv_coords, np.float64)[model.triangle_uvs[skin]][:, :, 0].mean(1))
    keep = (tile >= layout.first) & (tile < layout.first + layout.count)
    rows = skin[keep]
    if not np.array_equal(model.triangles[rows], layout.triangles) or len(rows) != len(tris[keep]):
        raise AssertionError("internal: the texture layout's triangles are not the model's skin")
    return rows


def _build_layout(model):
    from faceedit.render.texture import TextureLayout

    skin = skin_triangles(model)
    return TextureLayout.build(model.triangles[skin], model.uv_coords, model.triangle_uvs[skin],
                               first_tile=TEXTURE_FIRST_TILE, tile_count=TEXTURE_TILES, tile_size=TEXTURE_TILE)


def skin_texture_layout(model):
    """The skin's UV :class:`~faceedit.render.texture.TextureLayout` (from the model file when
    stored, else built; once per model)."""
    cached = model._cache.get(_LAYOUT_KEY)
    if cached is not None:
        return cached
    from faceedit.render.texture import TextureLayout

    arrays = stored_caches(model)
    if arrays is None:
        layout = _build_layout(model)
    else:
        layout = TextureLayout(
            triangles=np.asarray(model.triangles, np.int64)[arrays["texture_triangle_rows"]],
            first=TEXTURE_FIRST_TILE, count=TEXTURE_TILES, shape=(TEXTURE_TILE, TEXTURE_TILE * TEXTURE_TILES),
            texel_index=arrays["texture_texel_index"].astype(np.int64),
            texel_triangle=arrays["texture_texel_triangle"].astype(np.int64),
            texel_bary=np.asarray(arrays["texture_texel_bary"], np.float32))
    return model._cache.setdefault(_LAYOUT_KEY, layout)


def prepare_model(model, log: Callable[[str, float], None] | None = None, texture: bool = True) -> str:
    """Everything a first fit (and with ``texture`` the photo projection) needs, from the file
    when stored -> ``caches_state(model)``.  ``log(step, seconds)`` is told each step's time
    (the editor's start-up log)."""
    from faceedit.fit import prepare
    from faceedit.fit.contour import CandidateSet
    from faceedit.fit.solver import seed_candidates

    state = caches_state(model)
    t = time.perf_counter()
    arrays = stored_caches(model)
    if arrays is not None:
        seed_candidates(model, CandidateSet(ids=arrays["candidate_ids"].astype(np.int64),
                                            stencil_ids=arrays["candidate_stencil_ids"].astype(np.int64),
                                            stencil_triangles=arrays["candidate_stencil_triangles"].astype(np.int64)))
    prepare(model)
    if log:
        log("fitter caches" + (" (from the model file)" if arrays is not None else " (computed)"), time.perf_counter() - t)
    if not texture:
        return state
    t = time.perf_counter()
    skin_texture_layout(model)
    if log:
        log("texture layout" + (" (from the model file)" if arrays is not None else " (computed)"), time.perf_counter() - t)
    return state


def refresh_model_file(model, path: str | Path) -> bool:
    """Write the model to ``path`` again with current caches (atomic) -> False when it cannot
    be written (a read-only install: the caches are then computed at each start)."""
    from faceedit.model.store import save_model

    caches = build_caches(model)
    try:
        save_model(model, path, caches=caches)
    except OSError:
        return False
    model._cache[CACHES_KEY] = (dict(caches[0], arrays=sorted(caches[1])), caches[1])
    return True


def ensure_cached_file(model, log: Callable[[str], None] | None = None) -> bool:
    """When the model's file (the one ``load_model`` read) has missing or stale caches, write it
    again with current ones -> True when it did; ``log(message)`` says what happened (a
    read-only file stays as it is: its caches are computed at every start)."""
    state = caches_state(model)
    path = model._cache.get(PATH_KEY)
    if state == "stored" or path is None:
        return False
    what = "has no start-up caches (an older format)" if state == "missing" else "has start-up caches of another version"
    ok = refresh_model_file(model, path)
    if log:
        log(f"the face model file {path} {what}: " + (
            "they were computed and written into it, the next start reads them" if ok else
            "they were computed but it cannot be written; run `faceedit model install` again to store them"))
    return ok
