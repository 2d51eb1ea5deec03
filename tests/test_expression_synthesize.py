"""Expression synthesis on real fixture photos: presets applied in the photo's pose, transfer,
neutralization, the open mouth, closing eyes, frontal synthesis, the cache, the texture hook, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.errors import Cancelled, ExpressionError


def _fit(model, name):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    img = shared_path("data", "fixtures", name + ".jpg")
    return load_image(img).rgb, fit_face(model, read_landmarks(img.with_suffix(".pts")))


@pytest.fixture(scope="module")
def lfpw(model):
    return _fit(model, "lfpw_image_0010")   # colour, lips closed, yaw ~ +26


@pytest.fixture(scope="module")
def takeo(model):
    return _fit(model, "takeo")   # grey, small, frontal


@pytest.fixture(scope="module")
def einstein(model):
    return _fit(model, "einstein")   # mouth open (tongue out)


def _weights(model, **kw):
    e = np.zeros(model.n_expression)
    for k, v in kw.items():
        e[list(model.expression_names).index(k)] = v
    return e


def _polygon(shape, points):
    import cv2

    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.rint(points).astype(np.int32)], 1)
    return mask.astype(bool)


def _face_box(model, fit, shape, grow):
    """The box around the fitted face (the model's face mask, as the photo shows it), grown by ``grow`` of its size."""
    from faceedit.render.texture import camera_points

    v = model.vertices(fit.identity, fit.expression)[model.vertex_masks["face"]]
    xy = camera_points(v, fit.pose)[0]
    lo, hi = xy.min(0), xy.max(0)
    pad = grow * (hi - lo)
    out = np.zeros(shape, bool)
    x0, y0 = np.maximum(0, np.floor(lo - pad)).astype(int)
    x1, y1 = np.ceil(hi + pad).astype(int)
    out[y0:y1, x0:x1] = True
    return out


def _projected_landmarks(model, fit, expression):
    from faceedit.render.texture import camera_points

    v = model.vertices(fit.identity, expression)
    return camera_points(v[np.asarray(fit.landmark_vertices)], fit.pose)[0]


def test_preset_applied_in_the_photos_pose(model, lfpw):
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize

    rgb, fit = lfpw
    for name in ("smiling", "surprised", "sad"):
        e = weights_vector(load_preset(name).weights, model.expression_names)
        r = synthesize(rgb, model, fit, e)
        assert r.image.shape == rgb.shape and r.image.dtype == np.uint8
        differs = np.any(r.image != rgb, axis=2)
        assert differs.any() and not (differs & ~r.changed).any()  # pixels differ only inside `changed`
        assert not (r.changed & ~_face_box(model, fit, rgb.shape[:2], 0.15)).any()  # ... which lies around the face
        assert r.coverage.any() and set(r.timings) >= {"render", "blend"}
    # a smile pulls the mouth corners up and out: the re-rendered corners are where the mesh put them
    e = weights_vector(load_preset("smiling").weights, model.expression_names)
    before = _projected_landmarks(model, fit, fit.expression)
    after = _projected_landmarks(model, fit, e)
    width = lambda p: np.linalg.norm(p[54] - p[48])  # noqa: E731
    assert width(after) > 1.05 * width(before)


def test_same_weights_give_each_person_their_own_expression(model, lfpw, takeo):
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize

    e = weights_vector(load_preset("surprised").weights, model.expression_names)
    for rgb, fit in (lfpw, takeo):
        r = synthesize(rgb, model, fit, e)
        # the identity is kept exactly: the cache's geometry is the person's identity plus the expression deltas
        np.testing.assert_allclose(r.cache.v_id, model.vertices(fit.identity, None), atol=1e-5)
    assert not np.allclose(lfpw[1].identity, takeo[1].identity)


def test_transfer_between_two_fixture_photos(model, takeo, einstein):
    from faceedit.expression.operations import transfer_weights
    from faceedit.expression.synthesize import synthesize

    rgb, fit = takeo
    _, other = einstein
    e = transfer_weights(other, model.expression_names)
    np.testing.assert_allclose(e, np.clip(other.expression, 0, 1))
    # by name: a fit listing the shapes in another order transfers the same weights
    from types import SimpleNamespace

    order = np.arange(model.n_expression)[::-1]
    shuffled = SimpleNamespace(expression_names=tuple(np.asarray(other.expression_names)[order]),
                               expression=np.asarray(other.expression)[order])
    np.testing.assert_allclose(transfer_weights(shuffled, model.expression_names), e)
    r = synthesize(rgb, model, fit, e)
    differs = np.any(r.image != rgb, axis=2)
    assert differs.sum() > 100 and not (differs & ~r.changed).any()
    # einstein's open mouth opens takeo's: the inner lip outline of the result is larger
    inner = lambda p: _polygon(rgb.shape[:2], p[60:68]).sum()  # noqa: E731
    assert inner(_projected_landmarks(model, fit, e)) > inner(_projected_landmarks(model, fit, fit.expression)) + 5
    with pytest.raises(ExpressionError, match="another face model"):
        transfer_weights(SimpleNamespace(expression_names=("smileBig",), expression=np.array([0.5])), model.expression_names)


def test_neutralization_zeroes_weights_and_changes_only_near_the_face(model, einstein):
    from faceedit.expression.operations import neutral_weights
    from faceedit.expression.synthesize import synthesize

    rgb, fit = einstein
    e = neutral_weights(model.expression_names)
    assert e.shape == (model.n_expression,) and not e.any()
    assert fit.expression.max() > 0.2  # einstein's own expression is not neutral
    r = synthesize(rgb, model, fit, e)
    differs = np.any(r.image != rgb, axis=2)
    near = _face_box(model, fit, rgb.shape[:2], 0.15)
    assert differs.sum() > 500
    assert not (differs & ~near).any() and not (differs & ~r.changed).any()
    assert differs.mean() < 0.2  # a face in a photo, not the photo
    # closing the open mouth covers the old teeth/tongue: the photo's inner-lip area changed
    mouth = _polygon(rgb.shape[:2], np.asarray(fit.target_landmarks)[60:68])
    assert differs[mouth].mean() > 0.8


def test_open_mouth_shows_teeth_inside_the_lip_outline(model, lfpw):
    import cv2

    from faceedit.expression.synthesize import synthesize

    rgb, fit = lfpw
    e = _weights(model, jawOpen=0.5, mouthUpperUp_L=0.6, mouthUpperUp_R=0.6)
    r = synthesize(rgb, model, fit, e)
    inner = _polygon(rgb.shape[:2], _projected_landmarks(model, fit, e)[60:68])
    assert inner.sum() > 300
    assert not r.cache.teeth_from_photo  # the photo's lips are closed: the palette
    hsv = cv2.cvtColor(r.image, cv2.COLOR_RGB2HSV)[inner].astype(int)
    hsv0 = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[inner].astype(int)
    teeth = (hsv[:, 2] > 140) & (hsv[:, 1] < 80)  # bright and weakly coloured (the lips are saturated)
    teeth0 = (hsv0[:, 2] > 140) & (hsv0[:, 1] < 80)
    assert teeth.mean() > 0.1 and teeth.mean() > 3 * teeth0.mean()
    # the rest of the opening is the mouth's interior, darker than the lips were
    assert hsv[:, 2].mean() < hsv0[:, 2].mean()


def test_closing_eyes_cover_them_with_skin(model, lfpw):
    from faceedit.expression.synthesize import synthesize

    rgb, fit = lfpw
    lm = np.asarray(fit.target_landmarks)
    eyes = _polygon(rgb.shape[:2], lm[36:42]) | _polygon(rgb.shape[:2], lm[42:48])
    r = synthesize(rgb, model, fit, _weights(model, eyeBlink_L=1.0, eyeBlink_R=1.0))
    lum = lambda im: im.astype(float) @ [0.299, 0.587, 0.114]  # noqa: E731
    before, after = lum(rgb)[eyes], lum(r.image)[eyes]
    # the open eye (dark iris and lashes, white sclera) becomes an even, skin-bright lid
    cheek = lum(rgb)[_polygon(rgb.shape[:2], np.array([lm[1], lm[31], lm[48], lm[4]]))]
    assert after.std() < 0.7 * before.std()
    assert abs(np.median(after) - np.median(cheek)) < abs(np.median(before) - np.median(cheek))
    assert np.mean(after < 60) < 0.5 * np.mean(before < 60)  # no dark smear of iris or liner over the lid (the lash line stays)


def test_cache_preview_frontal_and_hook(model, takeo):
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize

    rgb, fit = takeo
    e = weights_vector(load_preset("smiling").weights, model.expression_names)
    first = synthesize(rgb, model, fit, e)
    again = synthesize(rgb, model, fit, e, cache=first.cache)
    assert again.cache is first.cache
    np.testing.assert_array_equal(again.image, first.image)
    fresh = synthesize(rgb, model, fit, e * 0.5)
    np.testing.assert_array_equal(synthesize(rgb, model, fit, e * 0.5, cache=first.cache).image, fresh.image)
    # another photo rebuilds the cache
    other = synthesize(rgb[:, ::-1].copy(), model, fit, e, cache=first.cache)
    assert other.cache is not first.cache
    # the preview: same contract, quicker path
    p = synthesize(rgb, model, fit, e, cache=first.cache, quality="preview")
    differs = np.any(p.image != rgb, axis=2)
    assert differs.any() and not (differs & ~p.changed).any()
    # the photo's own expression changes nothing
    same = synthesize(rgb, model, fit, np.asarray(fit.expression), cache=first.cache)
    np.testing.assert_array_equal(same.image, rgb)
    assert not same.changed.any()
    # frontal: frontalize + expression on the warped photo
    f = synthesize(rgb, model, fit, e, frontal=True, size=160, cache=first.cache)
    assert f.image.shape == (160, 160, 3) and 0.2 < f.coverage.mean() < 0.9
    # the texture hook gets the atlas texture and the context, and what it returns is drawn
    seen = {}

    def hook(texture, ctx):
        seen.update(ctx)
        from dataclasses import replace

        red = texture.image.copy()
        red[:, :, 0] = 255
        return replace(texture, image=red)

    h = synthesize(rgb, model, fit, e, cache=first.cache, texture_hook=hook)
    assert set(seen) == {"model", "fit", "expression", "source_expression", "atlas"}
    np.testing.assert_array_equal(seen["expression"], e)
    inside = h.changed & first.coverage
    assert h.image[inside][:, 0].mean() > first.image[inside][:, 0].mean() + 25
    # a hook that changes the texture shows also where the geometry does not move (wrinkles on a
    # still eye corner): with the photo's own expression, the hooked face is drawn, the rest kept
    still = synthesize(rgb, model, fit, np.asarray(fit.expression), cache=first.cache, texture_hook=hook)
    assert still.changed.mean() > 0.5 * first.coverage.mean()
    diff = np.any(still.image != rgb, axis=2)
    assert not (diff & ~still.changed).any()
    assert still.image[still.changed][:, 0].mean() > rgb[still.changed][:, 0].mean() + 25
    with pytest.raises(Cancelled):
        synthesize(rgb, model, fit, e, cache=first.cache, cancel=lambda: True)


def test_each_new_texture_hook_is_drawn_not_a_freed_ones_cached_texture(model, takeo):
    """The cache remembers the last hook's texture; a new hook (a freed one's id is soon reused by
    CPython) is always run, so an edited plug-in or a new wrinkle choice shows at once."""
    from dataclasses import replace

    from faceedit.expression.synthesize import synthesize

    rgb, fit = takeo
    e = _weights(model, jawOpen=0.4)
    first = synthesize(rgb, model, fit, e)
    means = []
    for level in (0, 255, 0, 255):
        def hook(texture, ctx, level=level):
            img = texture.image.copy()
            img[:, :, 0] = level
            return replace(texture, image=img)

        r = synthesize(rgb, model, fit, e, cache=first.cache, texture_hook=hook)
        means.append(r.image[r.changed & first.coverage][:, 0].mean())
        del hook, r
    assert means[1] > means[0] + 100 and means[3] > means[2] + 100, means


def test_bad_input_is_refused_with_clear_errors(model, takeo):
    from dataclasses import replace

    from faceedit.expression.synthesize import synthesize

    rgb, fit = takeo
    e = np.zeros(model.n_expression)
    with pytest.raises(ExpressionError, match="another face model"):
        synthesize(rgb, model, replace(fit, identity=np.zeros(50)), e)
    with pytest.raises(ExpressionError, match="another size"):
        synthesize(np.zeros((60, 40, 3), np.uint8), model, fit, e)
    with pytest.raises(ExpressionError, match="RGB image"):
        synthesize(rgb[:, :, 0], model, fit, e)
    with pytest.raises(ExpressionError, match="52 expression weights"):
        synthesize(rgb, model, fit, np.zeros(52))
    with pytest.raises(ExpressionError, match="finite"):
        synthesize(rgb, model, fit, np.full(model.n_expression, np.nan))
    with pytest.raises(ExpressionError, match=r"\[0, 1\]"):
        synthesize(rgb, model, fit, np.full(model.n_expression, 2.0))
    with pytest.raises(ExpressionError, match="quality"):
        synthesize(rgb, model, fit, e, quality="draft")
    with pytest.raises(ExpressionError, match="32 to 4096"):
        synthesize(rgb, model, fit, e, frontal=True, size=8)


def test_render_geometry_source_map_follows_the_second_corner_set(model, lfpw):
    """render_geometry(source_px=) maps each pixel to where its surface point sits in the second corner
    set: given the same corners as the texture's it equals ``texel``; given the fit's own projection it
    is the pixel itself (the kernels and the numpy fall-back alike)."""
    import faceedit.render.renderer as renderer
    from faceedit.expression.synthesize import photo_parts
    from faceedit.render.texture import camera_points

    rgb, fit = lfpw
    atlas = photo_parts(model, float(fit.pose.scale)).atlas
    xy, z = camera_points(model.vertices(fit.identity, fit.expression), fit.pose)
    h, w = rgb.shape[:2]
    r = renderer.render_geometry(xy, z, atlas.triangles, atlas.corner_px, (h, w), source_px=atlas.corner_px)
    assert r.coverage.sum() > 5000
    np.testing.assert_allclose(r.source[r.coverage], r.texel[r.coverage], atol=1e-3)
    assert renderer.render_geometry(xy, z, atlas.triangles, atlas.corner_px, (h, w)).source is None
    ys, xs = np.nonzero(r.coverage)
    for kernels in (True, False):
        saved = renderer.native
        if not kernels:
            renderer.native = lambda: None
        try:
            s = renderer.render_geometry(xy, z, atlas.triangles, atlas.corner_px, (h, w), source_px=xy[atlas.triangles]).source
        finally:
            renderer.native = saved
        np.testing.assert_allclose(s[ys, xs], np.stack([xs, ys], 1), atol=2e-2)


def test_render_in_a_box_is_the_uncropped_render(model, lfpw):
    """The speed path's render of a box (the triangles outside it culled first, ``outside_box``; the
    second map from ``source_points``) is, pixel for pixel, the crop of the whole photo's render with
    every triangle (triangle ids, texels, depth, source map), with the kernels and the numpy fall-back."""
    import faceedit.render.renderer as renderer
    from faceedit.expression.synthesize import outside_box, photo_parts
    from faceedit.render.texture import camera_points

    rgb, fit = lfpw
    atlas = photo_parts(model, float(fit.pose.scale)).atlas
    e = np.asarray(fit.expression, np.float64).copy()
    e[model.expression_names.index("jawOpen")] = 0.6
    xy, z = camera_points(model.vertices(fit.identity, e), fit.pose)
    src = camera_points(model.vertices(fit.identity, fit.expression), fit.pose)[0]
    h, w = rgb.shape[:2]
    lm = np.asarray(fit.target_landmarks)
    x0, y0 = (np.floor(lm[48:68].min(0)) - 7).astype(int)  # a box around the mouth: its sides cut triangles
    x1, y1 = (np.ceil(lm[48:68].max(0)) + 5).astype(int)
    box = (int(x0), int(y0), int(x1), int(y1))
    for kernels in (True, False):
        saved = renderer.native
        if not kernels:
            renderer.native = lambda: None
        try:
            whole = renderer.render_geometry(xy, z, atlas.triangles, atlas.corner_px, (h, w), source_px=src[atlas.triangles])
            cull = outside_box(xy, atlas.triangles, box)
            assert 0 < cull.sum() < cull.size - 100
            crop = renderer.render_geometry(xy - (x0, y0), z, atlas.triangles, atlas.corner_px, (y1 - y0, x1 - x0), cull=cull,
                                            source_points=src)
        finally:
            renderer.native = saved
        assert crop.coverage.sum() > 1000
        np.testing.assert_array_equal(crop.triangle, whole.triangle[y0:y1, x0:x1])
        np.testing.assert_allclose(crop.depth, whole.depth[y0:y1, x0:x1], rtol=0, atol=1e-9)  # (-inf alike)
        np.testing.assert_allclose(crop.texel, whole.texel[y0:y1, x0:x1], atol=2e-3)
        np.testing.assert_allclose(crop.source, whole.source[y0:y1, x0:x1], atol=2e-3)


def test_the_preview_stays_close_to_the_full_result(model, lfpw):
    """The preview (a smaller render for a large face, a coarser image-plane mesh, a feathered edge)
    changes only pixels inside its ``changed`` region and stays close to the full-quality result there
    (measured on the London set: mean |difference| ~3 levels); the preview scale falls with the face's
    size, and its anchors are a subset of the full mesh's."""
    from faceedit.expression import synthesize as syn

    rgb, fit = lfpw
    e = np.asarray(fit.expression, np.float64).copy()
    e[model.expression_names.index("jawOpen")] = 0.5
    e[model.expression_names.index("mouthSmile_L")] = 0.6
    full = syn.synthesize(rgb, model, fit, e)
    prev = syn.synthesize(rgb, model, fit, e, cache=full.cache, quality="preview")
    assert not np.any(np.any(prev.image != rgb, axis=2) & ~prev.changed)
    both = full.changed | prev.changed
    assert full.changed.sum() > 5000 and (full.changed & prev.changed).sum() > 0.8 * full.changed.sum()
    diff = np.abs(prev.image.astype(int) - full.image.astype(int)).max(2)[both]
    assert diff.mean() < 6.0 and np.percentile(diff, 90) < 16
    assert syn.preview_scale(100.0) == syn.PREVIEW_SCALE and syn.preview_scale(4000.0) == 0.25
    assert syn.preview_scale(4 * syn.PREVIEW_FACE_PX) < syn.preview_scale(3 * syn.PREVIEW_FACE_PX) < syn.PREVIEW_SCALE
    c = full.cache
    assert c.preview_anchors is not None and np.isin(c.preview_anchors, c.anchors).all()
    assert 0.1 * c.anchors.size < c.preview_anchors.size < 0.5 * c.anchors.size


def test_direct_sampling_keeps_the_photo_sharp(model, lfpw):
    """A re-render of the photo's own face (every weight nudged: the whole face is drawn again) stays
    closer to the photo and as sharp with the direct photo sampling than through the atlas copy
    (photo -> texel -> pixel blurs it); the neutralized face is drawn from the photo too."""
    import cv2

    import faceedit.expression.synthesize as syn

    rgb, fit = lfpw
    e = np.clip(np.asarray(fit.expression) + 0.02, 0, 1)
    out = {}
    for flag in (True, False):
        saved = syn.DIRECT_SAMPLING
        syn.DIRECT_SAMPLING = flag
        try:
            out[flag] = syn.synthesize(rgb, model, fit, e)
        finally:
            syn.DIRECT_SAMPLING = saved
    face = out[True].coverage & out[False].coverage
    assert face.sum() > 5000

    def err(res):
        return float(np.abs(res.image.astype(np.float32) - rgb)[face].mean())

    def sharp(img):
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        return float(np.abs(cv2.Laplacian(g, cv2.CV_32F))[face].mean())

    assert err(out[True]) < 0.9 * err(out[False])
    assert sharp(out[True].image) > 1.08 * sharp(out[False].image)
    assert sharp(out[True].image) > 0.85 * sharp(rgb)
    assert out[True].cache.direct.sum() > 0.3 * out[True].cache.parts.draw.sum()


def test_neutral_baseline_keeps_the_persons_own_face(model):
    """The shipped neutral baseline names the shapes the fitter also gives neutral faces; neutralizing a
    real smiling photo (London 016, whose fits put cheekPuff and noseSneer on her neutral face too) keeps the fitted
    weights up to it, removes the smile above it, and looks more like his real neutral photo to dlib's
    recognition than taking every weight to zero."""
    import faceedit.expression.synthesize as syn
    from faceedit.evaluation.embedding import face_descriptor
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks

    names = list(model.expression_names)
    base = syn.neutral_baseline(names)
    assert base.shape == (model.n_expression,) and base.min() >= 0 and base.max() <= 1
    assert base[names.index("noseSneer_L")] > 0.2 and base[names.index("mouthSmile_L")] < 0.2
    photos = {}
    for kind in ("smiling", "neutral"):
        rgb = load_image(shared_path("data", "london-set", f"016_{kind}.jpg")).rgb[::2, ::2].copy()
        d = detect_landmarks(rgb, variants=1, detector="hog")
        photos[kind] = (rgb, d, fit_face(model, d.landmarks))
    rgb, det, fit = photos["smiling"]
    zero = np.zeros(model.n_expression)
    kept = syn.kept_expression(model, fit, zero)
    close = names.index("mouthClose")
    others = np.arange(model.n_expression) != close
    np.testing.assert_allclose(kept[others], np.minimum(fit.expression, base)[others])
    assert kept[close] >= min(fit.expression[close], base[close])  # raised only to close the lips (close_kept_lips)
    np.testing.assert_array_equal(syn.kept_expression(model, fit, np.asarray(fit.expression)), fit.expression)
    assert kept[names.index("mouthSmile_L")] < 0.5 * fit.expression[names.index("mouthSmile_L")]
    real = face_descriptor(photos["neutral"][0], photos["neutral"][1].box)

    def distance(img):
        return float(np.linalg.norm(face_descriptor(img, detect_landmarks(img, variants=1, detector="hog").box) - real))

    with_base = syn.synthesize(rgb, model, fit, zero)
    saved = syn.NEUTRAL_BASELINE
    syn.NEUTRAL_BASELINE = {}
    try:
        without = syn.synthesize(rgb, model, fit, zero)
    finally:
        syn.NEUTRAL_BASELINE = saved
    assert distance(with_base.image) < distance(without.image) - 0.02


def test_closing_mouth_shades_the_teeth_in_the_gap(model, einstein):
    """Nearly closing einstein's open mouth (jawOpen 0.1; Neutralize closes it fully): the mouth interior
    still seen through the nearly closed lips
    is drawn darker than lit teeth (GAP_LIGHT), and only there (the pixels that differ are darker and
    lie near the mouth)."""
    import faceedit.expression.synthesize as syn

    rgb, fit = einstein
    nearly = _weights(model, jawOpen=0.1)
    lv = np.asarray(fit.landmark_vertices)
    from faceedit.render.texture import camera_points

    xy_old = camera_points(model.vertices(fit.identity, fit.expression), fit.pose)[0]
    xy_new = camera_points(model.vertices(fit.identity, syn.kept_expression(model, fit, nearly)), fit.pose)[0]
    assert syn.mouth_gap_shade(xy_old, lv) == 1.0 and syn.mouth_gap_shade(xy_new, lv) < 0.6
    shaded = syn.synthesize(rgb, model, fit, nearly)
    saved = syn.GAP_LIGHT
    syn.GAP_LIGHT = None
    try:
        lit = syn.synthesize(rgb, model, fit, nearly, cache=shaded.cache)
    finally:
        syn.GAP_LIGHT = saved
    diff = np.any(shaded.image != lit.image, axis=2)
    assert diff.sum() > 20
    lum = lambda im: im.astype(float) @ [0.299, 0.587, 0.114]  # noqa: E731
    assert lum(shaded.image)[diff].mean() < 0.8 * lum(lit.image)[diff].mean()
    lm = np.asarray(fit.target_landmarks)
    near = _polygon(rgb.shape[:2], lm[[48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59]])
    import cv2

    near = cv2.dilate(near.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    assert (diff & near).sum() > 0.9 * diff.sum()


def test_neutralize_closes_the_mouth_and_keeps_no_smile(model, einstein):
    """The neutral baseline keeps no smile and no lip-parting shape but the person's own jawOpen level,
    whose lip gap mouthClose closes: neutralizing einstein's open mouth (jawOpen ~0.3) closes the lips
    in the mesh (the inner-lip gap at the darkest gap shade)."""
    import faceedit.expression.synthesize as syn
    from faceedit.render.texture import camera_points

    rgb, fit = einstein
    names = list(model.expression_names)
    kept = syn.kept_expression(model, fit, np.zeros(model.n_expression))
    for name in ("mouthSmile_L", "mouthSmile_R", "mouthUpperUp_L", "mouthUpperUp_R"):
        assert kept[names.index(name)] == 0.0, name
    base = syn.neutral_baseline(names)
    assert 0 < kept[names.index("jawOpen")] <= base[names.index("jawOpen")] < 0.2
    xy = camera_points(model.vertices(fit.identity, kept), fit.pose)[0]
    assert syn.mouth_gap_shade(xy, np.asarray(fit.landmark_vertices)) == syn.GAP_MIN_SHADE


def test_kept_weights_do_not_part_the_lips(model):
    """London 002 smiles with her teeth showing; her fit explains part of her own face with noseSneer
    and jawOpen (kept by the neutral baseline), which lift the upper lip and drop the jaw.  Neutralized,
    the mesh's inner lips meet (close_kept_lips adds mouthClose, for the kept shapes' gap and the identity's
    own), not held apart over the teeth, and dlib finds a smaller mouth opening on the result photo than
    without the closing."""
    import faceedit.expression.synthesize as syn
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.render.texture import camera_points

    rgb = load_image(shared_path("data", "london-set", "002_smiling.jpg")).rgb[::2, ::2].copy()
    fit = fit_face(model, detect_landmarks(rgb, variants=1, detector="hog").landmarks)
    names = list(model.expression_names)
    zero = np.zeros(model.n_expression)
    kept = syn.kept_expression(model, fit, zero)
    plain = np.maximum(zero, np.minimum(fit.expression, syn.neutral_baseline(names)))  # the kept weights unclosed
    assert kept[names.index("mouthClose")] > plain[names.index("mouthClose")]
    np.testing.assert_array_equal(np.delete(kept, names.index("mouthClose")), np.delete(plain, names.index("mouthClose")))
    lv = np.asarray(fit.landmark_vertices)

    def gap(e):  # px, the mean of the inner-lip pairs in the photo
        p = camera_points(model.vertices(fit.identity, e), fit.pose)[0][lv]
        return float(np.mean([p[b, 1] - p[a, 1] for a, b in syn.LIP_PAIRS]))

    assert gap(plain) > gap(zero) + 2.0  # the kept shapes alone part the lips by some px
    # and the identity fitted on her parted lips keeps some of their gap (zero weights leave a slit over the
    # teeth): closing her photo's lips, the inner lips meet (LIP_SEAL_CM)
    assert syn.identity_lip_gap(model, fit) > 0.03
    assert gap(zero) > 0.5
    assert abs(gap(kept) - syn.LIP_SEAL_CM * fit.pose.scale) < 0.5
    # the target's own lip pose is not closed: synthesizing the fit's own weights changes nothing
    np.testing.assert_array_equal(syn.kept_expression(model, fit, np.asarray(fit.expression)), fit.expression)

    def opening(weights_fn):
        saved = syn.close_kept_lips
        syn.close_kept_lips = weights_fn
        try:
            img = syn.synthesize(rgb, model, fit, zero).image
        finally:
            syn.close_kept_lips = saved
        return syn.open_mouth_area(detect_landmarks(img, variants=1, detector="hog").landmarks)

    assert opening(syn.close_kept_lips) < 0.7 * opening(lambda model, fit, target, kept: kept)


@pytest.mark.parametrize("person", ["016", "030"])
def test_neutralized_teeth_smile_shows_closed_lips_not_a_dark_slit(model, person):
    """London 016 / 030 smile with their teeth showing.  Neutralized, the lips close over them: within the
    new outer lip outline few pixels are dark (under half the lips' median brightness) - not the slit of
    shaded teeth that showed where the lip margins had moved too little to be drawn, where the identity
    kept some of the smile's lip gap, and where dlib's inner-lip points sat on the teeth (A/B: the result
    with those three fixes undone, ``MOUTH_GROW`` 0, ``LIP_SEAL_CM`` None, no ``band_mouth``)."""
    import cv2

    import faceedit.expression.synthesize as syn
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.render.texture import camera_points

    rgb = load_image(shared_path("data", "london-set", f"{person}_smiling.jpg")).rgb[::2, ::2].copy()
    fit = fit_face(model, detect_landmarks(rgb, variants=1, detector="hog").landmarks)
    assert syn.open_mouth_area(fit.target_landmarks) > 100  # the photo shows the teeth
    zero = np.zeros(model.n_expression)

    def dark_share(undo: bool) -> float:
        saved = syn.MOUTH_GROW, syn.LIP_SEAL_CM
        if undo:
            syn.MOUTH_GROW, syn.LIP_SEAL_CM = 0.0, None
        try:
            cache = syn.build_cache(rgb, model, fit)
            if undo:
                cache.band_mouth = None
            image = syn.synthesize(rgb, model, fit, zero, cache=cache).image
            xy = camera_points(model.vertices(fit.identity, syn.kept_expression(model, fit, zero)), fit.pose)[0]
        finally:
            syn.MOUTH_GROW, syn.LIP_SEAL_CM = saved
        lips = np.zeros(rgb.shape[:2], np.uint8)
        cv2.fillPoly(lips, [np.round(xy[np.asarray(fit.landmark_vertices)[48:60]]).astype(np.int32)], 1)
        lum = image[lips.astype(bool)].astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
        return float((lum < 0.5 * np.median(lum)).mean())

    before, after = dark_share(True), dark_share(False)
    assert before > 0.04, before
    assert after < 0.03 and after < 0.5 * before, (before, after)


def test_a_slider_below_the_held_level_leaves_the_photo_as_it_is(model):
    """``held_weights`` names the shapes kept at the person's own level (London 016 smiling: her fit puts
    cheekPuff_R and noseSneer on her face); a target between 0 and that level gives the photo of 0 (but for the
    lips' gap, which follows the target), one above it changes the photo — which is why the editor says so beside the result."""
    import faceedit.expression.synthesize as syn
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks

    names = list(model.expression_names)
    rgb = load_image(shared_path("data", "london-set", "016_smiling.jpg")).rgb[::2, ::2].copy()
    fit = fit_face(model, detect_landmarks(rgb, variants=1, detector="hog").landmarks)
    zero = np.zeros(model.n_expression)
    held = syn.held_weights(model, fit, zero)
    assert "cheekPuff_R" in held and list(held.values()) == sorted(held.values(), reverse=True)
    cheek = names.index("cheekPuff_R")
    level = held["cheekPuff_R"]
    assert level == pytest.approx(min(fit.expression[cheek], syn.neutral_baseline(names)[cheek]))
    assert syn.held_weights(model, fit, np.asarray(fit.expression)) == {}
    half, above = zero.copy(), zero.copy()
    half[cheek], above[cheek] = 0.5 * level, min(1.0, level + 0.3)
    assert "cheekPuff_R" in syn.held_weights(model, fit, half) and "cheekPuff_R" not in syn.held_weights(model, fit, above)
    # below the level the mesh keeps the level: only mouthClose follows the target (close_kept_lips gives
    # the result the target's own lip gap, and cheekPuff parts the lips a little)
    close = names.index("mouthClose")
    others = np.arange(model.n_expression) != close
    np.testing.assert_array_equal(syn.kept_expression(model, fit, half)[others], syn.kept_expression(model, fit, zero)[others])
    base = syn.synthesize(rgb, model, fit, zero).image

    def changed(img):
        return int((np.abs(img.astype(np.int16) - base).max(2) > 2).sum())

    assert changed(syn.synthesize(rgb, model, fit, half).image) < 50
    assert changed(syn.synthesize(rgb, model, fit, above).image) > 2000


def test_a_cancelled_cache_build_stops_before_its_costly_steps(model, takeo):
    """``build_cache(cancel=)`` polls between its steps: cancelled after the first poll it raises
    Cancelled without projecting the texture; a cancel that never fires builds the same cache."""
    import faceedit.expression.synthesize as S

    rgb, fit = takeo
    polls: list = []
    with pytest.raises(Cancelled):
        S.build_cache(rgb, model, fit, cancel=lambda: polls.append(1) or True)
    assert len(polls) == 1  # stopped at the first poll (before the photo's texture is built)
    calls: list = []
    built = S.build_cache(rgb, model, fit, cancel=lambda: calls.append(1) and False)
    plain = S.build_cache(rgb, model, fit)
    assert len(calls) >= 3
    np.testing.assert_array_equal(built.texture.image, plain.texture.image)
    np.testing.assert_array_equal(built.old_triangle, plain.old_triangle)
    with pytest.raises(Cancelled):
        S.synthesize(rgb, model, fit, np.zeros(model.n_expression), cancel=lambda: True)


def _london_fit(model, name: str, stride: int):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks

    rgb = load_image(shared_path("data", "london-set", name + ".jpg")).rgb[::stride, ::stride].copy()
    return rgb, fit_face(model, detect_landmarks(rgb, variants=1, detector="hog").landmarks)


@pytest.mark.parametrize("person", ["020", "022"])
def test_neutralizing_closed_lips_opens_no_slit_of_teeth(model, person):
    """London 020 / 022 neutral, closed lips, at the full 1350 px: dlib's inner-lip points leave a sliver of a
    polygon (area > 1 px^2) that was taken for an open mouth, and the fit's mesh keeps its inner lips ~1 mm
    apart.  Neutralized, the old rules showed a slit of mouth interior (lit palette teeth, or the photo's lips
    taken for its teeth); now (``photo_mouth_open``, ``seal_closed_lips``) no interior pixel shows, and the
    photo's own weights still leave the photo as it is.  A/B: ``CLOSED_MOUTH_GAP`` None (the old rule)."""
    import faceedit.expression.synthesize as syn

    rgb, fit = _london_fit(model, f"{person}_neutral", 1)
    lm = np.asarray(fit.target_landmarks)
    assert syn.open_mouth_area(lm) > 1.0 and not syn.photo_mouth_open(lm)
    zero = np.zeros(model.n_expression)
    cache = syn.build_cache(rgb, model, fit)
    assert cache.xy_src is not None  # the lips sealed in the geometry moves are measured from
    image, interior = syn.mouth_interior_shown(rgb, model, fit, zero, cache)
    assert interior.sum() <= 5, interior.sum()
    np.testing.assert_array_equal(syn.synthesize(rgb, model, fit, np.asarray(fit.expression), cache=cache).image, rgb)
    saved = syn.CLOSED_MOUTH_GAP
    syn.CLOSED_MOUTH_GAP = None
    try:
        old = syn.build_cache(rgb, model, fit)
        _, old_interior = syn.mouth_interior_shown(rgb, model, fit, zero, old)
    finally:
        syn.CLOSED_MOUTH_GAP = saved
    assert old_interior.sum() >= 50, old_interior.sum()


def test_a_closed_mouth_photo_smiles_with_palette_teeth_not_its_lips(model):
    """London 044 neutral (closed lips, 675 px): the photo's 'seen teeth' are its lips, which the old rule
    took for the teeth's colour (a pink, lip-textured row of teeth in every smile).  A smile with teeth drawn
    on it now gets the palette (the bright half of the interior's pixels about grey: red - green < 25 grey
    levels, was > 40)."""
    import faceedit.expression.synthesize as syn

    rgb, fit = _london_fit(model, "044_neutral", 2)
    smile = _weights(model, jawOpen=0.15, mouthSmile_L=0.8, mouthSmile_R=0.8)

    def teeth_redness(cache) -> float:
        image, interior = syn.mouth_interior_shown(rgb, model, fit, smile, cache)
        px = image[interior].astype(np.float32)
        assert len(px) > 200
        lum = px @ np.array([0.299, 0.587, 0.114], np.float32)
        bright = px[lum >= np.median(lum)]
        return float(np.median(bright[:, 0] - bright[:, 1]))

    cache = syn.build_cache(rgb, model, fit)
    assert not cache.teeth_from_photo
    assert teeth_redness(cache) < 25
    saved = syn.CLOSED_MOUTH_GAP
    syn.CLOSED_MOUTH_GAP = None
    try:
        old = syn.build_cache(rgb, model, fit)
        assert old.teeth_from_photo
        assert teeth_redness(old) > 40
    finally:
        syn.CLOSED_MOUTH_GAP = saved


@pytest.mark.parametrize("person", ["016", "030"])
def test_the_lip_band_is_filled_smoothly_not_in_blocks(model, person):
    """London 016 / 030 smiling (teeth): the lip-margin texels over the photo's teeth get no photo colour.  The
    symmetric fill gave them its coarse pull-push blocks (edges of 14-34 grey levels in the band's |Laplacian|,
    99th percentile: a pale rectangle or streak across the neutralized lips); ``fill_lip_band`` fills them
    harmonically from the lips around (under 4).  A/B: ``LIP_BAND_HARMONIC`` False."""
    import faceedit.expression.synthesize as syn

    rgb, fit = _london_fit(model, f"{person}_smiling", 2)

    def roughness(harmonic: bool) -> float:
        saved = syn.LIP_BAND_HARMONIC
        syn.LIP_BAND_HARMONIC = harmonic
        try:
            cache = syn.build_cache(rgb, model, fit)
        finally:
            syn.LIP_BAND_HARMONIC = saved
        atlas = cache.parts.atlas
        h, w = cache.texture.image.shape[:2]
        band = np.zeros(h * w, bool)
        band[atlas.texel_index[cache.band_mouth[atlas.texel_triangle]]] = True
        band = band.reshape(h, w)
        y = cache.texture.image.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
        inner = band[1:-1, 1:-1] & band[:-2, 1:-1] & band[2:, 1:-1] & band[1:-1, :-2] & band[1:-1, 2:]
        assert inner.sum() > 300
        lap = 4 * y[1:-1, 1:-1] - y[:-2, 1:-1] - y[2:, 1:-1] - y[1:-1, :-2] - y[1:-1, 2:]
        return float(np.percentile(np.abs(lap[inner]), 99))

    assert roughness(True) < 4.0 < 10.0 < roughness(False)
