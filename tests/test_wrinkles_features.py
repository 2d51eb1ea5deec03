"""Wrinkle features on real patches: a fixed length per region whatever the texture's size,
stable under small shifts and brightness changes, different between a smiling and a neutral
patch; the region energy is higher in smiles' nasolabial folds."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.features import (cut_patch, face_patches, face_texture, feature_dim, patch_features,
                                        wrinkle_energy)
from faceedit.wrinkles.match import distances
from faceedit.wrinkles.regions import PATCH_SIZE, REGIONS, region_boxes

PEOPLE = ("002", "010", "020")


@pytest.fixture(scope="module")
def faces(model):
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks

    out = {}
    for p in PEOPLE:
        for e in ("neutral", "smiling"):
            read = read_photo_landmarks(shared_path("data", "london-set", f"{p}_{e}.jpg"), None, None, "auto")
            fit = fit_face(model, read.landmarks)
            out[p, e] = (read.rgb, fit, face_patches(read.rgb, model, fit))
    return out


def _d(a, b):
    return float(distances(a, b[None, :])[0])


def test_fixed_length_at_any_texture_size(model, faces):
    rgb, fit, (_, patches, feats) = faces["010", "smiling"]
    big = face_texture(rgb, model, fit, tile=768)
    boxes = region_boxes(model)
    for r in REGIONS:
        assert patches[r].shape == (PATCH_SIZE[r][1], PATCH_SIZE[r][0], 3) and patches[r].dtype == np.uint8
        assert feats[r].shape == (feature_dim(r),) and feats[r].dtype == np.float32 and np.isfinite(feats[r]).all()
        f768 = patch_features(cut_patch(big.image, boxes[r], 768), r)
        assert f768.shape == feats[r].shape
        assert _d(f768, feats[r]) < 0.5, r   # the same skin, sampled from a finer texture


def test_stable_under_shift_and_brightness_but_not_expression(model, faces):
    boxes = region_boxes(model)
    for p in PEOPLE:
        rgb, fit, (tex, patches, feats) = faces[p, "smiling"]
        _, _, (_, _, neutral) = faces[p, "neutral"]
        for r in ("nasolabial_left", "nasolabial_right"):
            shifted = patch_features(cut_patch(tex.image, boxes[r], 512, shift=(1.0, 1.0)), r)
            darker = patch_features(np.clip(patches[r] * 0.75 + 12, 0, 255).astype(np.uint8), r)
            expr = _d(feats[r], neutral[r])
            assert _d(shifted, feats[r]) < 0.5 * expr, (p, r)
            assert _d(darker, feats[r]) < 0.5 * expr, (p, r)


def test_smiles_have_more_nasolabial_energy(faces):
    more = 0
    for p in PEOPLE:
        for r in ("nasolabial_left", "nasolabial_right"):
            e_s = wrinkle_energy(faces[p, "smiling"][2][1][r], r)
            e_n = wrinkle_energy(faces[p, "neutral"][2][1][r], r)
            assert e_s > 0 and e_n > 0
            more += e_s > e_n
    assert more == 2 * len(PEOPLE)
