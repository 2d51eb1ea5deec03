"""The eyes of a frontalized real photo: the eyeball's atlas texels hold what the photo shows
on the eye (render.atlas keeps ICT's hidden inner iris sphere out of the atlas, so it no longer
overwrites the sclera shell's texels and smears the eyes)."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


def _bilinear(img: np.ndarray, xy: np.ndarray) -> np.ndarray:
    import cv2

    m = xy.astype(np.float32).reshape(-1, 1, 2)
    return cv2.remap(img, m[..., 0], m[..., 1], cv2.INTER_LINEAR).reshape(-1, img.shape[2]).astype(np.float64)


@pytest.fixture(scope="module")
def frontal_eyes(model):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.render.frontalize import frontalize

    out = []
    for name in ("breakingbad", "lfpw_image_0010", "einstein"):  # yaw +45, +26, -28
        img = shared_path("data", "fixtures", name + ".jpg")
        rgb = load_image(img).rgb
        fit = fit_face(model, read_landmarks(img.with_suffix(".pts")))
        out.append((name, rgb, fit, frontalize(rgb, model, fit)))
    return out


def test_atlas_eye_part_is_the_sclera_shell_only(model):
    from faceedit.render.atlas import ATLAS_VERSION, atlas_for

    atlas = atlas_for(model, skin_tiles=1, skin_tile=256)
    m = model.vertex_masks
    eyes = atlas.triangles[atlas.part_slice("eyes")]
    assert eyes.shape[0] > 1000 and ATLAS_VERSION >= 2
    assert not (m["iris_left"] | m["iris_right"])[eyes].any()
    assert (m["sclera_left"] | m["sclera_right"])[eyes].all()
    # each eye texel is written by one surface point: no two eye triangles cover the same texel
    sl = atlas.part_slice("eyes")
    tri = atlas.texel_triangle
    idx = atlas.texel_index[(tri >= sl.start) & (tri < sl.stop)]
    assert np.unique(idx).size == idx.size


def test_frontal_eye_pixels_have_the_photos_colour_at_the_same_eye_point(model, frontal_eyes):
    """Every frontal pixel on an eyeball that the photo saw: its colour against the photo's at the
    same surface point (the pixel's triangle and barycentrics, projected with the fit's pose).
    With the inner sphere in the atlas the median differed by 21 grey levels on breakingbad (the
    smear); now ~1."""
    from faceedit.render.texture import camera_points

    m = model.vertex_masks
    eyeball = m["eyeball_left"] | m["eyeball_right"]
    for name, rgb, fit, r in frontal_eyes:
        v = model.vertices(fit.identity, fit.expression)
        tris = np.asarray(model.triangles, np.int64)
        on_eye = r.visible & (r.triangle >= 0)
        on_eye[on_eye] = eyeball[tris[r.triangle[on_eye]]].all(1)
        ys, xs = np.nonzero(on_eye)
        assert ys.size > 150, name
        t = tris[r.triangle[ys, xs]]
        out_xy = camera_points(v, r.pose)[0]
        a, b, c = out_xy[t[:, 0]], out_xy[t[:, 1]], out_xy[t[:, 2]]
        p = np.stack([xs, ys], 1).astype(np.float64)
        d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        w0 = ((b[:, 1] - c[:, 1]) * (p[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (p[:, 1] - c[:, 1])) / d
        w1 = ((c[:, 1] - a[:, 1]) * (p[:, 0] - c[:, 0]) + (a[:, 0] - c[:, 0]) * (p[:, 1] - c[:, 1])) / d
        w = np.stack([w0, w1, 1 - w0 - w1], 1)
        photo_xy = camera_points(v, fit.pose)[0]
        src = (photo_xy[t] * w[:, :, None]).sum(1)
        want = _bilinear(rgb, src)
        got = r.image[ys, xs, :3].astype(np.float64)
        err = np.abs(got - want).mean(1)
        assert np.median(err) < 12, (name, np.median(err))
        # the iris and pupil stay dark where the photo's are, the white stays light
        lum = lambda x: x @ np.array([0.299, 0.587, 0.114])  # noqa: E731
        dark, light = lum(want) < np.percentile(lum(want), 25), lum(want) > np.percentile(lum(want), 75)
        assert lum(got)[light].mean() - lum(got)[dark].mean() > 0.6 * (lum(want)[light].mean() - lum(want)[dark].mean()), name


def test_hidden_eye_is_filled_from_the_seen_one(model, frontal_eyes):
    """breakingbad (yaw +45): the far eye is partly hidden; its frontal eyeball pixels are not one
    flat colour (iris dark, white light) like the seen eye's."""
    name, rgb, fit, r = frontal_eyes[0]
    m = model.vertex_masks
    tris = np.asarray(model.triangles, np.int64)
    lum = r.image[:, :, :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    spreads = []
    for side in ("eyeball_left", "eyeball_right"):
        on = r.coverage & (r.triangle >= 0)
        on[on] = m[side][tris[r.triangle[on]]].all(1)
        assert on.sum() > 100, side
        spreads.append(np.percentile(lum[on], 90) - np.percentile(lum[on], 10))
    assert min(spreads) > 40, spreads
