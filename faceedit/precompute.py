"""Start-up caches: what the fitter and the texture projection derive from a face model once.

Two things cost time at every start when computed: the fitter's contour candidates
(``faceedit.fit.contour.contour_candidates``, ~0.5 s) and the editor's texture atlas
(``faceedit.render.atlas.build_atlas``: skin, eyeballs and mouth unwrapped, with the mirror
map, ~0.5 s).  Both depend only on the model and on a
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
CACHES_VERSION = 2
#: the editor's texture atlas (``faceedit.render.atlas.build_atlas`` options): skin UV tiles 0-1
TEXTURE_TILE = 512
ATLAS_OPTIONS = {"skin_tile": TEXTURE_TILE, "eye_tile": 128, "mouth_tile": 128, "skin_tiles": 2}
_ATLAS_KEY = "precompute.atlas"


def skin_triangles(model) -> np.ndarray:
    """Rows of ``model.triangles`` whose corners are all skin (``faceedit.render.atlas.skin_triangles``)."""
    from faceedit.render.atlas import skin_triangles as rows

    return rows(model)


def caches_spec() -> dict:
    """What this code's caches are built with (JSON-safe); compared with a file's to find stale ones."""
    from faceedit.fit.solver import candidate_args

    from faceedit.render.atlas import ATLAS_VERSION

    return {"version": CACHES_VERSION, "candidates": list(candidate_args()), "atlas": dict(ATLAS_OPTIONS),
            "atlas_version": ATLAS_VERSION}


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def stored_caches(model) -> dict | None:
    """The model's stored cache arrays when they are current, else None (none, or stale)."""
    stored = model._cache.get(CACHES_KEY)
    if stored is None:
        return None
    meta, arrays = stored
    spec = caches_spec()
    if not all(_same(meta.get(k), v) for k, v in spec.items()) or not isinstance(meta.get("atlas_parts"), list):
        return None
    return arrays


def caches_state(model) -> str:
    """"stored" (current caches in the file), "stale" (built by another version), or "missing"."""
    if model._cache.get(CACHES_KEY) is None:
        return "missing"
    return "stored" if stored_caches(model) is not None else "stale"


def build_caches(model) -> tuple[dict, dict]:
    """Compute the caches -> ``(meta, {name: array})`` for ``store.save_model(..., caches=)``."""
    from faceedit.fit import contour as C
    from faceedit.fit.solver import candidate_args

    cand = C.contour_candidates(model, *candidate_args())
    atlas = texture_atlas(model)
    parts = [[p.name, int(p.rows.size), int(p.layout.texel_index.size), [int(p.offset[0]), int(p.offset[1])],
              int(p.layout.first), int(p.layout.count), [int(p.layout.shape[0]), int(p.layout.shape[1])]]
             for p in atlas.parts]
    arrays = {
        "candidate_ids": cand.ids.astype(np.int32),
        "candidate_stencil_ids": cand.stencil_ids.astype(np.int32),
        "candidate_stencil_triangles": cand.stencil_triangles.astype(np.int32),
        "atlas_rows": atlas.rows.astype(np.int32),
        "atlas_corner_px": np.asarray(atlas.corner_px, np.float64),
        "atlas_texel_index": atlas.texel_index.astype(np.int32),
        "atlas_texel_triangle": atlas.texel_triangle.astype(np.int32),
        "atlas_texel_bary": atlas.texel_bary.astype(np.float32),
        "atlas_mirror": np.asarray(atlas.mirror, np.float32),
    }
    return dict(caches_spec(), atlas_shape=[int(atlas.shape[0]), int(atlas.shape[1])], atlas_parts=parts), arrays


def _atlas_from_arrays(model, meta: dict, arrays: dict):
    """The :class:`~faceedit.render.atlas.Atlas` that ``build_caches`` stored (parts rebuilt from
    the atlas arrays: each part is a run of its triangles and texels)."""
    from faceedit.render.atlas import Atlas, AtlasPart
    from faceedit.render.texture import TextureLayout

    rows = arrays["atlas_rows"].astype(np.int64)
    tris = np.asarray(model.triangles, np.int64)[rows]
    cpx = np.asarray(arrays["atlas_corner_px"], np.float64)
    index = arrays["atlas_texel_index"].astype(np.int64)
    ttri = arrays["atlas_texel_triangle"].astype(np.int64)
    bary = np.asarray(arrays["atlas_texel_bary"], np.float32)
    h, w = meta["atlas_shape"]
    parts, f0, t0 = [], 0, 0
    for name, n_rows, n_texels, (ox, oy), first, count, (ph, pw) in meta["atlas_parts"]:
        fs, ts = slice(f0, f0 + n_rows), slice(t0, t0 + n_texels)
        yy, xx = np.divmod(index[ts], w)
        lay = TextureLayout(triangles=tris[fs], first=int(first), count=int(count), shape=(int(ph), int(pw)),
                            texel_index=(yy - oy) * pw + (xx - ox), texel_triangle=ttri[ts] - f0,
                            texel_bary=bary[ts], corner_px=cpx[fs] - np.array([ox, oy], np.float64))
        parts.append(AtlasPart(str(name), rows[fs], lay, (int(ox), int(oy))))
        f0, t0 = f0 + n_rows, t0 + n_texels
    return Atlas(triangles=tris, rows=rows, corner_px=cpx, shape=(int(h), int(w)), texel_index=index,
                 texel_triangle=ttri, texel_bary=bary, parts=parts, mirror=np.asarray(arrays["atlas_mirror"], np.float32))


def texture_atlas(model):
    """The editor's texture :class:`~faceedit.render.atlas.Atlas` (``ATLAS_OPTIONS``): from the
    model file when stored, else built; once per model (thread-safe enough: two threads may
    both build it, one result is kept)."""
    cached = model._cache.get(_ATLAS_KEY)
    if cached is not None:
        return cached
    arrays = stored_caches(model)
    if arrays is None:
        from faceedit.render.atlas import atlas_for

        atlas = atlas_for(model, **ATLAS_OPTIONS)
    else:
        atlas = _atlas_from_arrays(model, model._cache[CACHES_KEY][0], arrays)
    return model._cache.setdefault(_ATLAS_KEY, atlas)


def skin_texture_layout(model):
    """The skin's UV texture layout (tiles 0-1): the skin part of :func:`texture_atlas`."""
    return texture_atlas(model).part("skin").layout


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
    texture_atlas(model)
    if log:
        log("texture atlas" + (" (from the model file)" if arrays is not None else " (computed)"), time.perf_counter() - t)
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
