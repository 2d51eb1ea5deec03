"""Building a wrinkle table from real photos: source naming schemes, pairing with the neutral
photo, resuming, bad photos skipped with a logged reason; the hooks that neutralize and
synthesize wrinkles; the `faceedit wrinkles` commands."""

from __future__ import annotations

import csv
import os
import shutil

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.build import BuildError, build_table, read_build_source, write_failure_log
from faceedit.wrinkles.regions import REGIONS
from faceedit.wrinkles.table import WrinkleTable

PEOPLE = ("002", "010", "011", "020")


def _london(folder, people=PEOPLE):
    folder.mkdir(exist_ok=True)
    for p in people:
        for e in ("neutral", "smiling"):
            os.symlink(shared_path("data", "london-set", f"{p}_{e}.jpg"), folder / f"{p}_{e}.jpg")
    return folder


@pytest.fixture(scope="module")
def built(tmp_path_factory, model_path):
    """A table of four London people, built in two steps (stopped after 3 photos, then resumed),
    with a damaged photo and a smile without its neutral in the source."""
    root = tmp_path_factory.mktemp("wr")
    src = _london(root / "src")
    (src / "099_neutral.jpg").write_bytes(b"not a jpeg at all")
    shutil.copy(shared_path("data", "london-set", "030_smiling.jpg"), src / "098_smiling.jpg")
    table = root / "t.sqlite"
    seen = []
    first = build_table(src, table, workers=1, model_path=str(model_path), progress=seen.append,
                        should_stop=lambda: len(seen) >= 4)
    second = build_table(src, table, workers=2, model_path=str(model_path))
    return root, src, table, first, second, seen


def test_build_source_schemes(tmp_path):
    yale, ignored = read_build_source(shared_path("data", "yale"))
    exprs = {e.expression for e in yale}
    assert {"neutral", "smiling", "sad", "surprised", "sleepy", "wink"} <= exprs   # normal -> neutral, happy -> smiling
    assert not exprs & {"glasses", "centerlight", "leftlight", "normal", "happy"}
    assert any("lighting or glasses" in f.reason for f in ignored)
    assert {e.person for e in yale} == {f"subject{k:02d}" for k in range(1, 11)}
    assert yale[0].expression == "neutral"                                       # neutrals first
    london, _ = read_build_source(shared_path("data", "london-set"))
    assert len(london) == 140 and {e.expression for e in london} == {"neutral", "smiling"}
    per = tmp_path / "per"
    (per / "ann").mkdir(parents=True)
    os.symlink(shared_path("data", "london-set", "001_neutral.jpg"), per / "ann" / "Normal.jpg")
    os.symlink(shared_path("data", "london-set", "001_smiling.jpg"), per / "ann" / "smiling.jpg")
    e, _ = read_build_source(per)
    assert [(x.person, x.expression) for x in e] == [("ann", "neutral"), ("ann", "smiling")]
    man = tmp_path / "m.csv"
    man.write_text("person,expression,image\nbob,Happy,%s\nbob,normal,%s\n"
                   % (shared_path("data", "london-set", "002_smiling.jpg"), shared_path("data", "london-set", "002_neutral.jpg")))
    e, _ = read_build_source(man)
    assert [(x.person, x.expression) for x in e] == [("bob", "neutral"), ("bob", "smiling")]
    bad = tmp_path / "bad.csv"
    bad.write_text("who,image\nx,y.jpg\n")
    with pytest.raises(BuildError, match="bad.csv.*person, expression and image"):
        read_build_source(bad)
    with pytest.raises(BuildError, match="no such folder"):
        read_build_source(tmp_path / "nothing")


def test_build_pairs_resumes_and_logs_failures(built):
    root, src, table, first, second, seen = built
    assert first.interrupted and first.added >= 1
    assert second.skipped == first.added                        # resumed: nothing redone
    assert first.added + second.added == 2 * len(PEOPLE)
    reasons = {os.path.basename(f.path): f.reason for f in second.failures}
    assert "099_neutral.jpg" in reasons and "098_smiling.jpg" in reasons
    assert "no neutral photo of person 098" in reasons["098_smiling.jpg"]
    assert "099_neutral.jpg" in reasons["099_neutral.jpg"] or "image" in reasons["099_neutral.jpg"].lower()
    log = write_failure_log(root / "fail.csv", second)
    rows = list(csv.DictReader(open(log)))
    assert {os.path.basename(r["path"]) for r in rows} == {"099_neutral.jpg", "098_smiling.jpg"}
    with WrinkleTable.open(table) as t:
        assert t.count() == 2 * len(PEOPLE) * len(REGIONS)       # whole photos only, each with 5 rows
        assert t.persons() == sorted(PEOPLE) and t.expressions() == ["neutral", "smiling"]
        for p in PEOPLE:
            n = {r.region: r for r in t.rows(person=p, expression="neutral")}
            for r in t.rows(person=p, expression="smiling"):
                # each smile row carries the same person's neutral patch
                np.testing.assert_array_equal(t.neutral_patch(r.id), t.patch(n[r.region].id))
                assert r.source_path.endswith(f"{p}_smiling.jpg")
        assert not t.has_source("0" * 64)


def _layer_corr(patch, donor, model, region):
    """Correlation of two patches' wrinkle layers (luminance contrast) where the blend mask is full."""
    from faceedit.wrinkles.apply import LAYER_SIGMA, contrast
    from faceedit.wrinkles.features import luminance, patch_mask

    full = patch_mask(model, region) > 0.99
    a = contrast(luminance(patch), LAYER_SIGMA)[full]
    b = contrast(luminance(donor), LAYER_SIGMA)[full]
    return float(np.corrcoef(a, b)[0, 1])


def _check_regions(model, t, before, after, step, neutral: bool):
    """The regions a hook step changed reach the energy it aimed at (measured on the result), in the
    expression's direction, with the donor's layer mixed in; the gated ones are untouched."""
    from faceedit.wrinkles.features import patch_mask, wrinkle_energy

    assert step["energy"], "no region changed"
    assert any(r.startswith("nasolabial") for r in step["energy"])   # where this set's smiles differ most
    for r in REGIONS:
        if r not in step["energy"]:
            np.testing.assert_array_equal(after[r], before[r])
            continue
        e_own, goal, reached = step["energy"][r]
        mask = patch_mask(model, r)
        assert wrinkle_energy(before[r], r, mask) == pytest.approx(e_own, rel=1e-4)
        assert (goal < e_own) if neutral else (goal > e_own), r
        measured = wrinkle_energy(after[r], r, mask)
        # the texture gets what the plan reached, most of the way to the goal (a goal far beyond the
        # photo's energy can be cut short by the brightness bounds, RATIO)
        assert measured == pytest.approx(reached, rel=0.15), (r, e_own, goal, reached, measured)
        assert abs(measured - goal) < 0.6 * abs(e_own - goal), (r, e_own, goal, measured)
        donor = t.neutral_patch(step["rows"][r]) if neutral else t.patch(step["rows"][r])
        assert _layer_corr(after[r], donor, model, r) > _layer_corr(before[r], donor, model, r) + 0.03, r


def test_neutralize_hook_takes_the_matched_neutral_layer(model, built):
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks
    from faceedit.wrinkles.apply import WrinkleHook
    from faceedit.wrinkles.features import cut_patches, face_texture, patch_mask
    from faceedit.render.frontalize import frontal_parts

    _, _, table, *_ = built
    read = read_photo_landmarks(shared_path("data", "london-set", "010_smiling.jpg"), None, None, "auto")
    fit = fit_face(model, read.landmarks)
    tex = face_texture(read.rgb, model, fit, 512)
    atlas = frontal_parts(model, 512).atlas
    with WrinkleTable.open(table) as t:
        hook = WrinkleHook(t, exclude_person="010", strength=1.0)
        ctx = {"model": model, "fit": fit, "expression": np.zeros(model.n_expression),
               "source_expression": np.asarray(fit.expression), "atlas": atlas}
        out = hook(tex, ctx)
        use = hook.last
        assert use.source == "smiling" and use.target == "neutral"        # told by the wrinkles themselves
        assert use.neutralize["person"] != "010" and use.neutralize["amount"] == 1.0 and not use.synthesize
        assert out.image.shape == tex.image.shape and out.image is not tex.image
        changed = np.abs(out.image.astype(int) - tex.image.astype(int)).max(2) > 0
        assert changed.any()
        before, after = cut_patches(tex.image, model, atlas), cut_patches(out.image, model, atlas)
        _check_regions(model, t, before, after, use.neutralize, neutral=True)
        # outside the five boxes nothing changed
        from faceedit.wrinkles.regions import region_boxes
        inside = np.zeros(changed.shape, bool)
        for b in region_boxes(model).values():
            x0, y0, x1, y1 = b.px(512)
            inside[int(y0):int(y1) + 2, int(x0):int(x1) + 2] = True
        assert not (changed & ~inside).any()
        # the same expression as the photo's: nothing to neutralize or synthesize
        same = WrinkleHook(t, source="smiling", target="smiling")
        assert same(tex, ctx) is tex
        # synthesis of a smile on a neutral face adds fold energy from a smiling donor
        readn = read_photo_landmarks(shared_path("data", "london-set", "011_neutral.jpg"), None, None, "auto")
        fitn = fit_face(model, readn.landmarks)
        texn = face_texture(readn.rgb, model, fitn, 512)
        from faceedit.expression.presets import load_preset, weights_vector
        from faceedit.wrinkles.apply import SYNTHESIS_STRENGTH

        smile = weights_vector(load_preset("smiling").weights, model.expression_names)
        syn = WrinkleHook(t, target="smiling", exclude_person="011", synthesis_strength=1.0)
        ctxn = dict(ctx, fit=fitn, source_expression=np.asarray(fitn.expression), expression=smile)
        outn = syn(texn, ctxn)
        assert syn.last.source == "neutral" and syn.last.synthesize["person"] != "011"
        assert syn.last.synthesize["amount"] == pytest.approx(1.0)
        half = WrinkleHook(t, exclude_person="011")                        # target read from the weights
        half(texn, dict(ctxn, expression=0.5 * smile))
        assert half.last.target == "smiling"
        assert half.last.synthesize["amount"] == pytest.approx(0.5 * SYNTHESIS_STRENGTH)
        b, a = cut_patches(texn.image, model, atlas), cut_patches(outn.image, model, atlas)
        _check_regions(model, t, b, a, syn.last.synthesize, neutral=False)
        only = WrinkleHook(t, target="smiling", exclude_person="011", synthesis_strength=1.0,
                           regions={"synthesize": ("nasolabial_left",)})
        one = cut_patches(only(texn, ctxn).image, model, atlas)
        assert set(only.last.synthesize["energy"]) == {"nasolabial_left"}
        for r in REGIONS:
            if r != "nasolabial_left":
                np.testing.assert_array_equal(one[r], b[r])
        with pytest.raises(ValueError, match="unknown wrinkle regions"):
            WrinkleHook(t, regions={"synthesize": ("forehead",)})
        for r in REGIONS:
            # the colour stays the photo's: mean colour over the blend mask moves little
            w = patch_mask(model, r)[:, :, None]
            assert np.abs((a[r] * w).sum((0, 1)) / w.sum() - (b[r] * w).sum((0, 1)) / w.sum()).max() < 6, r


def test_cli_info_list_export_match(built, model_path, capsys, tmp_path):
    from faceedit.cli import main

    _, _, table, *_ = built
    assert main(["wrinkles", "info", str(table)]) == 0
    out = capsys.readouterr().out
    assert "40 rows" in out and "4 people" in out and "nasolabial_left" in out
    assert main(["wrinkles", "list", str(table), "--region", "glabella", "--expression", "smiling"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 + len(PEOPLE) and all("\tglabella\t" in x for x in lines[1:])
    assert main(["wrinkles", "export", str(table), "--out", str(tmp_path / "ex"), "--region", "glabella"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "ex" / "rows.csv")))
    assert len(rows) == 2 * len(PEOPLE) and all((tmp_path / "ex" / r["patch"]).is_file() for r in rows)
    assert main(["wrinkles", "match", str(shared_path("data", "london-set", "010_smiling.jpg")), "--table", str(table),
                 "--model", str(model_path), "--expression", "smiling"]) == 0
    out = capsys.readouterr().out
    assert "Eq. 5 nasolabial_left" in out and "Eq. 6 person 010 distance 0.0000" in out   # its own rows are in the table
    damaged = tmp_path / "damaged.sqlite"
    damaged.write_bytes(table.read_bytes()[:4096] + b"\0" * 100)
    assert main(["wrinkles", "info", str(damaged)]) == 1
    assert "damaged.sqlite" in capsys.readouterr().err


def test_synthesize_with_wrinkles(built, model, model_path, capsys, tmp_path):
    """`faceedit synthesize --wrinkles`: the smile's wrinkles come from the table, the change stays
    inside the synthesis's changed area, and without the option the result is geometry only."""
    from faceedit.cli import main
    from faceedit.io.images import load_image

    _, _, table, *_ = built
    photo = str(shared_path("data", "london-set", "020_neutral.jpg"))
    geo, wr = tmp_path / "geo.png", tmp_path / "wr.png"
    assert main(["synthesize", photo, "--preset", "smiling", "--model", str(model_path), "--out", str(geo)]) == 0
    assert "wrinkles:" not in capsys.readouterr().out
    assert main(["synthesize", photo, "--preset", "smiling", "--model", str(model_path), "--wrinkles", str(table),
                 "--out", str(wr)]) == 0
    out = capsys.readouterr().out
    from faceedit.wrinkles.apply import SYNTHESIS_STRENGTH

    assert f"wrinkles: photo neutral, target smiling; synthesized x{SYNTHESIS_STRENGTH:.2f} from person" in out
    a, b = load_image(geo).rgb.astype(int), load_image(wr).rgb.astype(int)
    diff = np.abs(a - b).max(2) > 0
    assert diff.any() and diff.mean() < 0.05       # a few small regions of the face
    assert main(["synthesize", photo, "--neutral", "--model", str(model_path), "--wrinkles", str(tmp_path / "none.sqlite"),
                 "--out", str(tmp_path / "x.png")]) == 1
    assert "none.sqlite" in capsys.readouterr().err
