"""Wrinkle transfer on real London patches: plan_region finds the donor amount that gives a region
the wrinkle energy asked for (more, by adding the donor's layer; less, by rebuilding the layer), and
the detail band keeps the region's tone and shading while its wrinkle energy changes."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.apply import LAYER_SIGMA, blend_layer, blend_mixed, contrast, layer_ratio, plan_region
from faceedit.wrinkles.features import cut_patches, luminance, patch_mask, wrinkle_energy
from faceedit.wrinkles.regions import keep_out_polygons, region_boxes

REGION = "nasolabial_left"


@pytest.fixture(scope="module")
def textures(model):
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks
    from faceedit.render.frontalize import frontal_parts
    from faceedit.wrinkles.features import face_texture

    out = {}
    for name in ("002_neutral", "010_smiling"):
        read = read_photo_landmarks(shared_path("data", "london-set", f"{name}.jpg"), None, None, "auto")
        out[name] = face_texture(read.rgb, model, fit_face(model, read.landmarks), 512).image
    return out, frontal_parts(model, 512).atlas


def _patches(model, textures, name):
    tex, atlas = textures
    return cut_patches(tex[name], model, atlas)


@pytest.mark.parametrize("factor, mix", [(1.6, None), (0.6, 0.5), (0.6, 0.0)])
def test_plan_region_reaches_the_energy_asked_for(model, textures, factor, mix):
    mask = patch_mask(model, REGION)
    own = _patches(model, textures, "002_neutral")[REGION]
    donor = contrast(luminance(_patches(model, textures, "010_smiling")[REGION]), LAYER_SIGMA)
    e_own = wrinkle_energy(own, REGION, mask)
    goal = factor * e_own
    alpha, beta, reached = plan_region(own, donor, mask, REGION, goal, mix, detail_sigma=3.0)
    assert reached == pytest.approx(goal, rel=0.03)
    if mix is None:                       # more wrinkles: the photo's layer kept whole, the donor's added
        assert alpha == 1.0 and beta > 0
    elif mix == 0.0:                      # fewer, without the donor: the photo's own detail attenuated
        assert 0 < alpha < 1 and beta == 0
    else:
        assert 0 < alpha < 1 and beta > 0
    # what the plan says is what the texture gets (measured on the patch cut from the result)
    tex, atlas = textures
    out = blend_mixed(tex["002_neutral"], region_boxes(model)[REGION], 512, donor, alpha, beta,
                      keep_out_polygons(model), True, 3.0)
    measured = wrinkle_energy(cut_patches(out, model, atlas)[REGION], REGION, mask)
    assert measured == pytest.approx(goal, rel=0.12)
    assert abs(measured - goal) < 0.5 * abs(e_own - goal)


def test_detail_band_keeps_tone_and_shading(model, textures):
    import cv2

    own = _patches(model, textures, "002_neutral")[REGION]
    donor = contrast(luminance(_patches(model, textures, "010_smiling")[REGION]), LAYER_SIGMA)
    c_own = contrast(luminance(own), LAYER_SIGMA)
    w = patch_mask(model, REGION)
    inner = w > 0.99
    lum = luminance(own)
    shift = {}
    for sigma in (0.0, 3.0):
        ratio = layer_ratio(c_own, donor, w, 1.0, 2.0, sigma)
        new = lum * ratio
        # the low frequencies (blur at the layer's scale) of the luminance, before and after
        lo = cv2.GaussianBlur(new, (0, 0), LAYER_SIGMA) - cv2.GaussianBlur(lum, (0, 0), LAYER_SIGMA)
        shift[sigma] = float(np.abs(lo[inner]).mean())
        assert np.std((new - lum)[inner]) > 2.0          # the detail did change
    assert shift[3.0] < 0.6 * shift[0.0], shift


def test_blend_layer_amount_moves_the_layer_to_the_donor(model, textures):
    """The preview's call (amount 1, positional keep-out): the region's layer becomes the donor's."""
    tex, atlas = textures
    donor_patch = _patches(model, textures, "010_smiling")[REGION]
    donor = contrast(luminance(donor_patch), LAYER_SIGMA)
    before = _patches(model, textures, "002_neutral")[REGION]
    out = blend_layer(tex["002_neutral"], region_boxes(model)[REGION], 512, donor, 1.0, keep_out_polygons(model))
    after = cut_patches(out, model, atlas)[REGION]
    full = patch_mask(model, REGION) > 0.99

    def corr(a, b):
        return float(np.corrcoef(contrast(luminance(a), LAYER_SIGMA)[full], contrast(luminance(b), LAYER_SIGMA)[full])[0, 1])

    assert corr(after, donor_patch) > max(0.5, corr(before, donor_patch) + 0.2)
    assert blend_layer(tex["002_neutral"], region_boxes(model)[REGION], 512, donor, 0.0) is not tex["002_neutral"]
    np.testing.assert_array_equal(blend_layer(tex["002_neutral"], region_boxes(model)[REGION], 512, donor, 0.0),
                                  tex["002_neutral"])
