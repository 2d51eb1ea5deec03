"""The five wrinkle regions, defined once in UV space, land where they should on real fitted
faces (checked against the photo's landmarks), for frontal and turned faces, neutral and smiling."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.regions import REGIONS, keep_out_polygons, region_boxes, region_mask, surface_points

FACES = [("london-set", "010_smiling.jpg", None), ("london-set", "020_neutral.jpg", None),
         ("fixtures", "einstein.jpg", "einstein.pts"), ("aflw2000-subset", "image00081.jpg", "image00081.pts")]


@pytest.fixture(scope="module")
def fitted(model):
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks

    out = []
    for folder, name, pts in FACES:
        read = read_photo_landmarks(shared_path("data", folder, name), shared_path("data", folder, pts) if pts else None,
                                    None, "auto")
        out.append((name, read.landmarks, fit_face(model, read.landmarks)))
    return out


def _centres(model, fit):
    from faceedit.render.frontalize import frontal_parts
    from faceedit.render.texture import camera_points

    atlas = frontal_parts(model, 512).atlas
    boxes = region_boxes(model)
    v = model.vertices(fit.identity, fit.expression)
    uv = np.array([boxes[r].center for r in REGIONS])
    p = surface_points(model, atlas, uv, v)
    assert np.isfinite(p).all(), "every region centre lies on the mesh"
    return dict(zip(REGIONS, camera_points(p, fit.pose)[0]))


def test_regions_land_on_eye_corners_glabella_and_nasolabial_folds(model, fitted):
    for name, lm, fit in fitted:
        c = _centres(model, fit)
        ew = np.linalg.norm(lm[39] - lm[36])  # the right eye's width, px
        # crow's feet: beside the outer eye corners, outward, at their height
        assert lm[36, 0] - 1.2 * ew < c["eye_corner_right"][0] < lm[36, 0], name
        assert lm[45, 0] < c["eye_corner_left"][0] < lm[45, 0] + 1.2 * ew, name
        for r, k in (("eye_corner_right", 36), ("eye_corner_left", 45)):
            assert abs(c[r][1] - lm[k, 1]) < 0.6 * ew, (name, r)
        # glabella: between the inner brow ends, above the nose root, not above the brows' top
        g = c["glabella"]
        assert lm[21, 0] < g[0] < lm[22, 0], name
        assert lm[17:27, 1].min() - 0.6 * ew < g[1] < lm[27, 1], name
        # nasolabial folds: outside the nostril wings, from the wing's height to the mouth corner's
        for r, wing, mouth, side in (("nasolabial_right", 31, 48, -1), ("nasolabial_left", 35, 54, 1)):
            x, y = c[r]
            assert side * (x - lm[wing, 0]) > 0, (name, r)
            assert side * (x - lm[mouth, 0]) < 1.0 * ew, (name, r)
            assert lm[wing, 1] - 0.5 * ew < y < lm[mouth, 1] + 0.3 * ew, (name, r)


def test_masks_keep_out_the_eyes_and_lips(model):
    from faceedit.wrinkles.regions import landmark_uvs

    boxes = region_boxes(model)
    polys = keep_out_polygons(model)
    lm = landmark_uvs(model)
    tile = 512
    shape = (640, 512)
    for r, k in (("eye_corner_right", range(36, 42)), ("eye_corner_left", range(42, 48)),
                 ("nasolabial_right", range(48, 60)), ("nasolabial_left", range(48, 60))):
        w, (y0, y1, x0, x1) = region_mask(boxes[r], shape, tile, keep_out=polys)
        assert w.max() == pytest.approx(1.0) and w.min() == 0.0
        inside = []
        for u, v in lm[list(k)]:
            x, y = int(round(u * tile - 0.5)) - x0, int(round((1 - v) * tile - 0.5)) - y0
            if 0 <= x < w.shape[1] and 0 <= y < w.shape[0]:
                inside.append(w[y, x])
        assert inside and max(inside) == 0.0, r   # the eye / lip outline points the box reaches get no layer
        w0, _ = region_mask(boxes[r], shape, tile)
        assert (w <= w0).all() and w.sum() < w0.sum()
