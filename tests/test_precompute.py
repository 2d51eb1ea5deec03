"""Start-up caches in the compiled model file (issue 13): stored at install, identical to the
computed ones, an old (format 1) file still loads and is brought up to date, stale caches are
not used, and a first fit's time is the fit alone."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from faceedit import precompute as P
from faceedit.fit import contour as C
from faceedit.fit import fit_face, solver
from faceedit.fit.solver import candidate_args
from faceedit.io.landmark_files import read_landmarks
from faceedit.model import load_model
from faceedit.model.store import CACHES_KEY, model_info
from datapaths import shared_path

FIXTURES = shared_path("data", "fixtures")


@pytest.fixture(scope="module")
def stored(model_path):
    m = load_model(model_path)
    assert P.caches_state(m) == "stored", "the test model is compiled by `faceedit model install`, with caches"
    return m


def _computed(model_path):
    m = load_model(model_path)
    m._cache.clear()  # forget what the file holds: everything is computed
    return m


def _old_format_file(model_path, dest):
    """The same model as a format-1 file (what FaceEdit wrote before issue 13: no caches)."""
    with np.load(model_path) as z:
        arrays = {k: z[k] for k in z.files if not k.startswith("cache_") and k != "meta"}
        meta = json.loads(bytes(z["meta"]).decode())
    meta["version"] = 1
    meta.pop("caches", None)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    with open(dest, "wb") as f:
        np.savez(f, **arrays)
    return dest


def test_stored_caches_equal_the_computed_ones(stored, model_path):
    computed = _computed(model_path)
    log = []
    assert P.prepare_model(stored, lambda step, s: log.append(step)) == "stored"
    assert log == ["fitter caches (from the model file)", "texture atlas (from the model file)"]
    assert P.prepare_model(computed) == "missing"
    key = C.candidates_key(*candidate_args())
    a, b = stored._cache[key], computed._cache[key]
    for name in ("ids", "stencil_ids", "stencil_triangles"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    aa, ab = P.texture_atlas(stored), P.texture_atlas(computed)
    assert aa.shape == ab.shape and aa.texel_index.size > 100_000
    for name in ("triangles", "rows", "corner_px", "texel_index", "texel_triangle", "texel_bary", "mirror"):
        assert np.array_equal(getattr(aa, name), getattr(ab, name)), name
    assert [p.name for p in aa.parts] == [p.name for p in ab.parts] == ["skin", "eyes", "mouth"]
    for pa, pb in zip(aa.parts, ab.parts):
        assert pa.offset == pb.offset and np.array_equal(pa.rows, pb.rows)
        for name in ("triangles", "texel_index", "texel_triangle", "texel_bary", "corner_px"):
            assert np.array_equal(getattr(pa.layout, name), getattr(pb.layout, name)), (pa.name, name)
        assert (pa.layout.shape, pa.layout.first, pa.layout.count) == (pb.layout.shape, pb.layout.first, pb.layout.count)
    assert P.skin_texture_layout(stored) is aa.part("skin").layout
    lm = read_landmarks(FIXTURES / "einstein.pts")
    fa, fb = fit_face(stored, lm), fit_face(computed, lm)
    assert np.array_equal(fa.identity, fb.identity) and fa.energy == fb.energy


def test_an_old_format_file_loads_and_is_brought_up_to_date(model_path, tmp_path):
    old = _old_format_file(model_path, tmp_path / "old.npz")
    m = load_model(old)
    assert P.caches_state(m) == "missing" and model_info(old).caches.startswith("none")
    assert P.prepare_model(m) == "missing"  # computed: the model works as before
    messages = []
    assert P.ensure_cached_file(m, messages.append)
    assert len(messages) == 1 and "has no start-up caches" in messages[0] and str(old) in messages[0]
    again = load_model(old)
    assert P.caches_state(again) == "stored" and model_info(old).format_version == 2
    assert not P.ensure_cached_file(again, messages.append) and len(messages) == 1  # nothing to do
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]


def test_an_unwritable_old_file_is_used_with_computed_caches(model_path, tmp_path, monkeypatch):
    from faceedit.model import store

    old = _old_format_file(model_path, tmp_path / "old.npz")
    m = load_model(old)

    def refused(*a, **k):
        raise PermissionError(13, "Permission denied", str(old))

    monkeypatch.setattr(store, "save_model", refused)
    messages = []
    assert not P.ensure_cached_file(m, messages.append)
    assert "cannot be written" in messages[0] and "faceedit model install" in messages[0]
    assert P.caches_state(m) == "missing" and P.prepare_model(m) == "missing"


def test_caches_of_another_version_are_stale_and_not_used(model_path, stored):
    m = load_model(model_path)
    meta, arrays = m._cache[CACHES_KEY]
    bad = {k: v.copy() for k, v in arrays.items()}
    bad["candidate_ids"] = bad["candidate_ids"][:5]  # what a different candidate rule might store
    m._cache[CACHES_KEY] = (dict(meta, candidates=[*meta["candidates"][:-1], 99]), bad)
    assert P.caches_state(m) == "stale" and P.stored_caches(m) is None
    P.prepare_model(m)
    key = C.candidates_key(*candidate_args())
    assert np.array_equal(m._cache[key].ids, stored._cache[key].ids)  # computed, not the stale ones


def test_a_first_fits_time_leaves_out_the_cache_build(model_path, monkeypatch):
    m = _computed(model_path)
    real = solver.fit_basis

    def slow_basis(model, options):
        time.sleep(0.5)  # stands for the one-off caches a first fit builds
        return real(model, options)

    monkeypatch.setattr(solver, "fit_basis", slow_basis)
    lm = read_landmarks(FIXTURES / "einstein.pts")
    t = time.perf_counter()
    fit = fit_face(m, lm)
    wall_ms = (time.perf_counter() - t) * 1000
    assert fit.fit_ms > 0 and fit.fit_ms <= wall_ms - 500
