"""The bad-input corpus: every reader of FaceEdit fed files a user may really hand it.

Nothing binary is committed: each case is a small function that writes its input under a
folder (``Case.build(folder) -> path handed to the reader``).  ``tests/test_corpus.py`` runs
every case in a temporary folder; ``python tests/corpus/make_corpus.py OUT`` writes them all
to ``OUT/<reader>/<case>/`` to try by hand (``faceedit OUT/image/text_as_jpg/holiday.jpg``).

A case either expects an error (``error``: the ``FaceEditError`` subclass the user sees; its
message must name the file) or, for unusual but valid files (CMYK, 16-bit, EXIF orientation...),
``error=None`` and ``check(result, path)`` asserts what the reader gave.

Readers (``READERS``, ``reader(path, ctx)``):

- ``image``       faceedit.io.images.load_image
- ``landmarks``   faceedit.io.landmark_files.read_landmarks (.pts, .json)
- ``project``     faceedit.session.load_project (.faceedit)
- ``model_install`` faceedit.model.install.install_model (folder / .zip / .tar.*) into
  ``ctx.installed``, a copy of a good compiled model that must stay byte-identical
- ``model_store`` faceedit.model.store.load_model (the compiled .npz)
- ``dataset``     faceedit.evaluation.dataset.load_dataset (evaluation folders)
- ``identity_manifest`` faceedit.evaluation.identity.read_manifest (the ``faceedit eval-identity`` CSV)
- ``batch_source`` faceedit.batch.read_source (``faceedit batch SOURCE``: a folder or a CSV manifest)
- ``wrinkle_table`` faceedit.wrinkles.table.WrinkleTable (open, every row, patch and feature vector)

Readers that do not exist on this branch yet have their place in ``PENDING``: add their
reader to ``READERS`` and their cases to ``CASES`` when they land (none left).
"""

from __future__ import annotations

import functools
import io
import json
import struct
import sys
import tarfile
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from faceedit.errors import BatchError, FaceEditError, ImageError, LandmarkFileError, ModelError, ModelNotInstalledError
from faceedit.evaluation.dataset import DatasetError
from faceedit.evaluation.identity import ManifestError, read_manifest
from faceedit.session import ProjectFileError
from faceedit.wrinkles.table import TableError


@dataclass
class Context:
    """What some readers need: the model's expression names (projects), the installed model
    file a failed install must leave alone."""

    expression_names: tuple[str, ...] = ()
    installed: Path | None = None


@dataclass(frozen=True)
class Case:
    reader: str
    name: str
    build: Callable[[Path], Path]
    error: type[FaceEditError] | None
    says: str = ""  # a phrase the error message must contain (lower case compare)
    check: Callable[[Any, Path], None] | None = None  # for error=None: what the result must be


CASES: list[Case] = []


def case(reader: str, name: str, error: type[FaceEditError] | None, says: str = "", check=None):
    def register(build):
        CASES.append(Case(reader, name, build, error, says, check))
        return build
    return register


# --------------------------------------------------------------------------- helpers
def noise_rgb(w: int = 200, h: int = 160, seed: int = 0) -> np.ndarray:
    """A deterministic photo-like RGB array (gradient + noise), ``(h, w, 3) uint8``."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([xx * 255 / w, yy * 255 / h, (xx + yy) * 127 / (w + h)], axis=2)
    return np.clip(base + rng.normal(0, 20, (h, w, 3)), 0, 255).astype(np.uint8)


def encoded(rgb: np.ndarray, fmt: str, **kw) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format=fmt, **kw)
    return buf.getvalue()


def png_header_only(width: int, height: int, depth: int = 8, colour: int = 2) -> bytes:
    """A PNG whose IHDR claims ``width x height`` followed by a tiny IDAT and IEND (no pixels)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


def write(folder: Path, name: str, data: bytes | str) -> Path:
    p = folder / name
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        p.write_text(data, encoding="utf-8")
    else:
        p.write_bytes(data)
    return p


def ibug_points(seed: int = 0) -> np.ndarray:
    """68 plausible points (a face outline in a 200x160 photo), ``(68, 2)`` px."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2 * np.pi, 68, endpoint=False)
    return np.stack([100 + 40 * np.cos(t), 80 + 50 * np.sin(t)], axis=1) + rng.normal(0, 1, (68, 2))


def pts_text(points, header: bool = True, n_points: int | None = None) -> str:
    body = "".join(f"{x} {y}\n" for x, y in points)
    if not header:
        return body
    n = len(points) if n_points is None else n_points
    return f"version: 1\nn_points: {n}\n{{\n{body}}}\n"


def landmark_json(points=None, **override) -> str:
    doc = {"format": "faceedit-landmarks", "version": 1, "convention": "ibug-68", "units": "px",
           "points": (ibug_points() if points is None else np.asarray(points)).tolist()}
    doc.update(override)
    return json.dumps(doc)


# --------------------------------------------------------------------------- images
@case("image", "text_as_jpg", ImageError, "not an image")
def _(d):
    return write(d, "holiday.jpg", "this is a text file, not a photo\n")


@case("image", "random_bytes_as_png", ImageError, "not an image")
def _(d):
    return write(d, "noise.png", np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())


@case("image", "pdf_as_jpeg", ImageError, "not an image")
def _(d):
    return write(d, "scan.jpeg", b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n1 0 obj\n<< /Type /Catalog >>\nendobj\n")


@case("image", "zero_bytes_jpg", ImageError, "empty")
def _(d):
    return write(d, "empty.jpg", b"")


@case("image", "one_by_one_png", ImageError, "too small")
def _(d):
    return write(d, "dot.png", encoded(np.zeros((1, 1, 3), np.uint8), "PNG"))


@case("image", "folder_named_jpg", ImageError, "folder")
def _(d):
    (d / "album.jpg").mkdir()
    return d / "album.jpg"


@case("image", "missing_file", ImageError, "no such file")
def _(d):
    return d / "gone.png"


def _truncated(fmt: str, ext: str, fraction: float | int):
    def build(d):
        data = encoded(noise_rgb(), fmt)
        cut = int(len(data) * fraction) if isinstance(fraction, float) else fraction
        return write(d, f"cut_{cut}{ext}", data[:cut])
    return build


for _fmt, _ext in (("JPEG", ".jpg"), ("PNG", ".png")):
    for _cut in (12, 0.1, 0.5, 0.97):
        case("image", f"truncated_{_fmt.lower()}_{_cut}", ImageError, "")(_truncated(_fmt, _ext, _cut))


@case("image", "corrupt_png_crc", ImageError, "")
def _(d):
    data = bytearray(encoded(noise_rgb(), "PNG"))
    data[len(data) // 2: len(data) // 2 + 16] = b"\xff" * 16  # damage the compressed pixels
    return write(d, "flipped.png", bytes(data))


@case("image", "huge_dimensions_header_only", ImageError, "megapixels")
def _(d):
    return write(d, "huge.png", png_header_only(50000, 50000))


@case("image", "wide_but_thin_header", ImageError, "too small")
def _(d):
    return write(d, "strip.png", png_header_only(1_000_000, 8))


def _check_rgb(expected: Callable[[Path], np.ndarray], atol: int = 0):
    def check(loaded, path):
        assert loaded.rgb.dtype == np.uint8 and loaded.rgb.ndim == 3 and loaded.rgb.shape[2] == 3
        want = expected(path)
        assert loaded.rgb.shape == want.shape, (loaded.rgb.shape, want.shape)
        assert np.abs(loaded.rgb.astype(int) - want.astype(int)).max() <= atol
    return check


@case("image", "cmyk_jpeg", None, check=_check_rgb(
    lambda p: np.asarray(Image.open(p).convert("RGB")), atol=0))
def _(d):
    buf = io.BytesIO()
    Image.fromarray(noise_rgb(80, 60)).convert("CMYK").save(buf, format="JPEG")
    return write(d, "print.jpg", buf.getvalue())


@case("image", "sixteen_bit_png", None, check=_check_rgb(
    lambda p: np.asarray(Image.fromarray(
        np.repeat((np.arange(64 * 48, dtype=np.uint32).reshape(48, 64) * 20 * 255 / 65535 + 0.5)
                  .astype(np.uint8)[:, :, None], 3, axis=2))), atol=1))
def _(d):
    grey = (np.arange(64 * 48, dtype=np.uint32).reshape(48, 64) * 20).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, format="PNG")
    return write(d, "deep.png", buf.getvalue())


def _palette_alpha_expected(p: Path) -> np.ndarray:
    rgba = np.asarray(Image.open(p).convert("RGBA")).astype(np.float64)
    a = rgba[..., 3:] / 255.0
    return np.clip(np.rint(rgba[..., :3] * a + 255 * (1 - a)), 0, 255).astype(np.uint8)


@case("image", "palette_with_alpha_png", None, check=_check_rgb(_palette_alpha_expected, atol=1))
def _(d):
    im = Image.fromarray(noise_rgb(64, 48)).quantize(16)
    im.info["transparency"] = 0
    buf = io.BytesIO()
    im.save(buf, format="PNG", transparency=0)
    return write(d, "logo.png", buf.getvalue())


def _exif_case(orientation: int):
    def build(d):
        im = Image.fromarray(noise_rgb(64, 48, seed=orientation))
        exif = Image.Exif()
        exif[0x0112] = orientation
        buf = io.BytesIO()
        im.save(buf, format="PNG", exif=exif.tobytes())
        return write(d, f"exif{orientation}.png", buf.getvalue())

    def expected(p):
        from PIL import ImageOps  # Pillow's own reading of the tag: an independent reference

        return np.asarray(ImageOps.exif_transpose(Image.open(p)).convert("RGB"))

    base = _check_rgb(expected)

    def check(loaded, path):
        base(loaded, path)
        assert loaded.exif_orientation == orientation
        assert loaded.size == ((48, 64) if orientation >= 5 else (64, 48))

    return build, check


for _o in range(1, 9):
    _b, _c = _exif_case(_o)
    case("image", f"exif_orientation_{_o}", None, check=_c)(_b)


# --------------------------------------------------------------------------- landmark files
@case("landmarks", "pts_zero_points", LandmarkFileError, "no points")
def _(d):
    return write(d, "none.pts", "version: 1\nn_points: 0\n{\n}\n")


@case("landmarks", "pts_67_points", LandmarkFileError, "67 points")
def _(d):
    return write(d, "short.pts", pts_text(ibug_points()[:67]))


@case("landmarks", "pts_69_points", LandmarkFileError, "69 points")
def _(d):
    return write(d, "long.pts", pts_text(np.vstack([ibug_points(), [[1.0, 2.0]]])))


@case("landmarks", "pts_nan", LandmarkFileError, "not finite")
def _(d):
    pts = ibug_points().tolist()
    pts[30][0] = float("nan")
    return write(d, "nan.pts", pts_text(pts))


@case("landmarks", "pts_inf", LandmarkFileError, "not finite")
def _(d):
    pts = ibug_points().tolist()
    pts[8] = [float("inf"), float("-inf")]
    return write(d, "inf.pts", pts_text(pts))


@case("landmarks", "pts_non_numeric", LandmarkFileError, "line")
def _(d):
    text = pts_text(ibug_points()).splitlines()
    text[10] = "left_eye 12.5"
    return write(d, "words.pts", "\n".join(text) + "\n")


@case("landmarks", "pts_wrong_header", LandmarkFileError, "key: value")
def _(d):
    return write(d, "header.pts", pts_text(ibug_points()).replace("version: 1", "version 1"))


@case("landmarks", "pts_header_count_mismatch", LandmarkFileError, "n_points: 70")
def _(d):
    return write(d, "count.pts", pts_text(ibug_points(), n_points=70))


@case("landmarks", "pts_unclosed", LandmarkFileError, "never closed")
def _(d):
    return write(d, "cut.pts", pts_text(ibug_points())[:-3])


@case("landmarks", "pts_binary", LandmarkFileError, "not a text file")
def _(d):
    return write(d, "photo.pts", encoded(noise_rgb(), "JPEG"))


@case("landmarks", "pts_empty", LandmarkFileError, "empty")
def _(d):
    return write(d, "blank.pts", "\n\n  \n")


@case("landmarks", "pts_three_numbers", LandmarkFileError, "two numbers")
def _(d):
    return write(d, "xyz.pts", "".join(f"{x} {y} 0\n" for x, y in ibug_points()))


@case("landmarks", "pts_very_long_line", LandmarkFileError, "line")
def _(d):
    text = pts_text(ibug_points()).splitlines()
    text[20] = "1.0 " * 50_000  # the message quotes the line cut short
    return write(d, "long_line.pts", "\n".join(text) + "\n")


@case("landmarks", "pts_is_a_pipe", LandmarkFileError, "not a regular file")
def _(d):
    import os

    os.mkfifo(d / "pipe.pts")  # reading it would block for ever
    return d / "pipe.pts"


@case("landmarks", "wrong_extension", LandmarkFileError, "unknown landmark file type")
def _(d):
    return write(d, "points.txt", pts_text(ibug_points()))


@case("landmarks", "json_not_json", LandmarkFileError, "not valid json")
def _(d):
    return write(d, "broken.json", landmark_json()[:-40])


@case("landmarks", "json_wrong_format", LandmarkFileError, "not a faceedit landmark file")
def _(d):
    return write(d, "other.json", json.dumps({"points": ibug_points().tolist()}))


@case("landmarks", "json_newer_version", LandmarkFileError, "version 2")
def _(d):
    return write(d, "v2.json", landmark_json(version=2))


@case("landmarks", "json_points_string", LandmarkFileError, "points")
def _(d):
    return write(d, "s.json", json.dumps({"format": "faceedit-landmarks", "version": 1, "points": "1 2 3 4"}))


@case("landmarks", "json_point_triples", LandmarkFileError, "pair of numbers")
def _(d):
    return write(d, "t.json", landmark_json(points=np.hstack([ibug_points(), np.zeros((68, 1))])))


@case("landmarks", "json_point_bool_and_string", LandmarkFileError, "pair of numbers")
def _(d):
    pts = ibug_points().tolist()
    pts[5] = [True, "12"]
    return write(d, "b.json", json.dumps({"format": "faceedit-landmarks", "version": 1, "points": pts}))


@case("landmarks", "json_point_text_with_newline", LandmarkFileError, "pair of numbers")
def _(d):
    pts = ibug_points().tolist()
    pts[0] = "12\n34"  # the message quotes it on one line
    return write(d, "nl.json", json.dumps({"format": "faceedit-landmarks", "version": 1, "points": pts}))


@case("landmarks", "json_huge_integer", LandmarkFileError, "")
def _(d):
    pts = ibug_points().tolist()
    text = json.dumps({"format": "faceedit-landmarks", "version": 1, "points": pts})
    return write(d, "big.json", text.replace(json.dumps(pts[0][0]), "1" + "0" * 400, 1))


@case("landmarks", "json_4301_digit_number", LandmarkFileError, "")
def _(d):
    pts = ibug_points().tolist()
    text = json.dumps({"format": "faceedit-landmarks", "version": 1, "points": pts})
    return write(d, "digits.json", text.replace(json.dumps(pts[0][0]), "7" * 4301, 1))


@case("landmarks", "json_deep_nesting", LandmarkFileError, "")
def _(d):
    return write(d, "deep.json", "[" * 100_000 + "]" * 100_000)


# --------------------------------------------------------------------------- projects
N_EXPR_NAMES = ("eyeBlink_L", "eyeBlink_R", "jawOpen")


@functools.lru_cache(maxsize=4)
def valid_project_bytes(expression_names: tuple[str, ...] = N_EXPR_NAMES) -> bytes:
    """A real .faceedit file (saved by ``save_project``: embedded photo, landmarks, a weight)."""
    import tempfile

    from faceedit.session import Session, save_project

    s = Session(expression_names)
    s.set_image(noise_rgb())
    s.set_detected(ibug_points())
    s.set_weight(expression_names[0], 0.25)
    with tempfile.TemporaryDirectory() as tmp:
        return save_project(s, Path(tmp) / "p.faceedit", embed_image=True).read_bytes()


def project_with(manifest_update: dict | None = None, files: dict[str, bytes] | None = None,
                 drop: tuple[str, ...] = (), raw_manifest: bytes | None = None) -> bytes:
    """A valid project with its manifest changed / members replaced or dropped."""
    src = zipfile.ZipFile(io.BytesIO(valid_project_bytes()))
    manifest = json.loads(src.read("project.json"))
    manifest.update(manifest_update or {})
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        if "project.json" not in drop:
            z.writestr("project.json", raw_manifest if raw_manifest is not None else json.dumps(manifest))
        for info in src.infolist():
            if info.filename != "project.json" and info.filename not in drop and info.filename not in (files or {}):
                z.writestr(info, src.read(info))
        for name, data in (files or {}).items():
            z.writestr(name, data)
    return out.getvalue()


@case("project", "truncated_project", ProjectFileError, "")
def _(d):
    data = valid_project_bytes()
    return write(d, "cut.faceedit", data[: len(data) // 2])


@case("project", "not_a_zip", ProjectFileError, "not a faceedit project")
def _(d):
    return write(d, "notes.faceedit", "just some notes\n" * 10)


@case("project", "empty_project", ProjectFileError, "empty")
def _(d):
    return write(d, "empty.faceedit", b"")


@case("project", "zip_without_manifest", ProjectFileError, "no project.json")
def _(d):
    return write(d, "photos.faceedit", project_with(drop=("project.json",)))


@case("project", "zip_header_name_length_damaged", ProjectFileError, "damaged")
def _(d):
    data = bytearray(valid_project_bytes())
    data[26:28] = (200).to_bytes(2, "little")  # the first local header's name length: zipfile quotes 200 raw bytes
    return write(d, "header.faceedit", bytes(data))


@case("project", "manifest_not_json", ProjectFileError, "damaged")
def _(d):
    return write(d, "bad.faceedit", project_with(raw_manifest=b'{"format": "faceedit-project", "version": 1,'))


@case("project", "manifest_other_format", ProjectFileError, "not a faceedit project")
def _(d):
    return write(d, "other.faceedit", project_with({"format": "something-else"}))


@case("project", "newer_version", ProjectFileError, "newer faceedit")
def _(d):
    return write(d, "future.faceedit", project_with({"version": 99}))


@case("project", "version_as_string", ProjectFileError, "damaged")
def _(d):
    return write(d, "v.faceedit", project_with({"version": "1"}))


@case("project", "landmarks_wrong_shape", ProjectFileError, "damaged")
def _(d):
    return write(d, "lm.faceedit", project_with({"landmarks": [[1, 2]] * 67}))


@case("project", "lock_index_infinite", ProjectFileError, "damaged")
def _(d):
    return write(d, "locks.faceedit", project_with(raw_manifest=json.dumps(
        json.loads(zipfile.ZipFile(io.BytesIO(valid_project_bytes())).read("project.json")) | {"locked": [1e400]}
    ).encode()))


@case("project", "weight_nan", ProjectFileError, "damaged")
def _(d):
    m = json.loads(zipfile.ZipFile(io.BytesIO(valid_project_bytes())).read("project.json"))
    m["weights"] = {N_EXPR_NAMES[0]: float("nan")}
    return write(d, "nan.faceedit", project_with(raw_manifest=json.dumps(m).encode()))  # json writes NaN


@case("project", "manifest_deep_nesting", ProjectFileError, "damaged")
def _(d):
    return write(d, "deep.faceedit", project_with(raw_manifest=b"[" * 100_000 + b"]" * 100_000))


@case("project", "embedded_photo_missing", ProjectFileError, "embedded photo")
def _(d):
    return write(d, "nophoto.faceedit", project_with(drop=("photo.png",)))


@case("project", "embedded_photo_not_png", ProjectFileError, "embedded photo")
def _(d):
    return write(d, "garbled.faceedit", project_with(files={"photo.png": b"not a png at all"}))


@case("project", "embedded_photo_bomb_header", ProjectFileError, "")
def _(d):
    return write(d, "bomb.faceedit", project_with(files={"photo.png": png_header_only(40000, 40000)}))


@case("project", "embedded_photo_bomb_110mp", ProjectFileError, "megapixels")
def _(d):
    # 11000 x 10000 px of one colour: ~100 kB compressed, 330 MB decoded; under Pillow's own
    # error threshold (2 x 89 Mpx), over FaceEdit's 100 Mpx limit
    buf = io.BytesIO()
    Image.new("L", (11000, 10000), 128).save(buf, format="PNG", optimize=False, compress_level=9)
    return write(d, "bomb110.faceedit", project_with(files={"photo.png": buf.getvalue()}))


@case("project", "referenced_photo_missing", ProjectFileError, "not found")
def _(d):
    return write(d, "moved.faceedit", project_with(
        {"image": {"width": 200, "height": 160, "embedded": None, "path": str(d / "gone.jpg"),
                   "relative_path": "gone.jpg", "sha256": None}}, drop=("photo.png",)))


@case("project", "image_entry_not_object", ProjectFileError, "damaged")
def _(d):
    return write(d, "img.faceedit", project_with({"image": ["photo.png"]}))


# --------------------------------------------------------------------------- model archives
ICT_EXPRESSIONS = ("eyeBlink_L", "jawOpen")


@functools.lru_cache(maxsize=4)
def ict_neutral_obj(n_vertices: int = 26719) -> bytes:
    """An OBJ with ``n_vertices`` vertices, one uv per vertex and fan faces over them."""
    k = np.arange(n_vertices)
    v = "".join(f"v {x:.3f} {y:.3f} 0.0\n" for x, y in zip(k % 200 * 0.1, k // 200 * 0.1))
    vt = "".join(f"vt {x:.4f} {y:.4f}\n" for x, y in zip(k % 200 / 200, k // 200 / 200))
    f = "".join(f"f {a}/{a} {a + 1}/{a + 1} {a + 2}/{a + 2}\n" for a in range(1, n_vertices - 1, 3))
    return (v + vt + f).encode()


def ict_index(landmarks=None, expressions=ICT_EXPRESSIONS) -> bytes:
    lms = list(range(0, 68 * 10, 10)) if landmarks is None else landmarks
    return json.dumps({"expressions": list(expressions), "idx_to_landmark_verts": lms}).encode()


def ict_members(neutral: bytes | None = None, other: bytes = b"v 0 0 0\n", index: bytes | None = None,
                skip: tuple[str, ...] = (), prefix: str = "FaceXModel/") -> dict[str, bytes]:
    """Files of an ICT-like source: every name the reader needs, small contents."""
    files = {"generic_neutral_mesh.obj": neutral if neutral is not None else ict_neutral_obj(),
             "vertex_indices.json": index if index is not None else ict_index()}
    for k in range(100):
        files[f"identity{k:03d}.obj"] = other
    for e in ICT_EXPRESSIONS:
        files[e + ".obj"] = other
    return {prefix + n: data for n, data in files.items() if n not in skip}


def zip_of(files: dict[str, bytes]) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return out.getvalue()


def tar_of(files: dict[str, bytes], links: dict[str, tuple[str, bytes]] | None = None, mode: str = "w:gz") -> bytes:
    """A tar of ``files``; ``links`` {name: (target, type)} adds symlinks (tarfile.SYMTYPE) or hard links."""
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode=mode) as t:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            t.addfile(info, io.BytesIO(data))
        for name, (target, kind) in (links or {}).items():
            info = tarfile.TarInfo(name)
            info.type = kind
            info.linkname = target
            t.addfile(info)
    return out.getvalue()


@case("model_install", "source_missing", ModelError, "not found")
def _(d):
    return d / "ict-facekit.zip"


@case("model_install", "not_an_archive", ModelError, "neither a folder")
def _(d):
    return write(d, "ict-facekit.zip", "<html>404 Not Found</html>\n")


@case("model_install", "source_is_a_pipe", ModelError, "pipe")
def _(d):
    import os

    os.mkfifo(d / "ict-facekit.tar.xz")  # tarfile.is_tarfile blocked for ever on it
    return d / "ict-facekit.tar.xz"


@case("model_install", "truncated_tar_xz", ModelError, "")
def _(d):
    from datapaths import MODEL_ARCHIVE

    with open(MODEL_ARCHIVE, "rb") as f:
        head = f.read(300_000)  # the real archive, cut short (a broken download)
    return write(d, "ict-facekit.tar.xz", head)


@case("model_install", "truncated_zip", ModelError, "")
def _(d):
    data = zip_of(ict_members())
    return write(d, "ict-facekit.zip", data[: len(data) * 2 // 3])


@case("model_install", "zip_without_model", ModelError, "generic_neutral_mesh.obj")
def _(d):
    return write(d, "ict-facekit.zip", zip_of({"README.md": b"# no model here\n"}))


@case("model_install", "empty_folder", ModelError, "generic_neutral_mesh.obj")
def _(d):
    (d / "ICT-FaceKit").mkdir()
    return d / "ICT-FaceKit"


@case("model_install", "missing_index", ModelError, "vertex_indices.json")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(skip=("vertex_indices.json",))))


@case("model_install", "missing_identity_objs", ModelError, "identity")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(skip=tuple(f"identity{k:03d}.obj" for k in range(40, 60)))))


@case("model_install", "index_not_json", ModelError, "not valid json")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(index=b'{"expressions": ["jawOpen"')))


@case("model_install", "index_huge_landmark", ModelError, "vertex_indices.json")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(index=ict_index([10**30] + list(range(67))))))


@case("model_install", "index_deep_nesting", ModelError, "vertex_indices.json")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(index=b"[" * 100_000 + b"]" * 100_000)))


@case("model_install", "neutral_wrong_vertex_count", ModelError, "has 3 vertices")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members(neutral=b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n")))


@case("model_install", "identity_wrong_vertex_count", ModelError, "identity000.obj has 1 vertices")
def _(d):
    return write(d, "ict-facekit.zip", zip_of(ict_members()))


@case("model_install", "folder_identity_wrong_vertex_count", ModelError, "identity000.obj has 1 vertices")
def _(d):
    for name, data in ict_members(prefix="ICT-FaceKit-master/FaceXModel/").items():
        write(d, name, data)
    return d / "ICT-FaceKit-master"


@case("model_install", "zip_member_without_name", ModelError, "without a name")
def _(d):
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr(zipfile.ZipInfo("\x00"), b"")  # zipfile cuts the name at NUL: "" (IndexError in is_dir)
    return write(d, "noname.zip", out.getvalue())


@case("model_install", "tar_dotdot_members", ModelError, "outside")
def _(d):
    return write(d, "evil.tar.gz", tar_of(ict_members(prefix="../../FaceXModel/")))


@case("model_install", "tar_absolute_members", ModelError, "outside")
def _(d):
    return write(d, "abs.tar.gz", tar_of(ict_members(prefix="/tmp/FaceXModel/")))


@case("model_install", "tar_symlink_member", ModelError, "link")
def _(d):
    files = ict_members(skip=("identity000.obj",))
    return write(d, "links.tar.gz", tar_of(files, {"FaceXModel/identity000.obj": ("/etc/passwd", tarfile.SYMTYPE)}))


@case("model_install", "tar_hardlink_member", ModelError, "link")
def _(d):
    files = ict_members(skip=("identity001.obj",))
    return write(d, "hard.tar", tar_of(files, {"FaceXModel/identity001.obj": ("../../../etc/passwd", tarfile.LNKTYPE)},
                                       mode="w"))


@case("model_install", "zip_dotdot_members", ModelError, "outside")
def _(d):
    return write(d, "evil.zip", zip_of(ict_members(prefix="../FaceXModel/")))


# --------------------------------------------------------------------------- compiled model store
@case("model_store", "store_missing", ModelNotInstalledError, "no face model installed")
def _(d):
    return d / "ict-facekit.npz"


@case("model_store", "store_not_npz", ModelError, "damaged")
def _(d):
    return write(d, "ict-facekit.npz", "not numpy\n")


@case("model_store", "store_truncated", ModelError, "damaged")
def _(d):
    buf = io.BytesIO()
    np.savez(buf, neutral=np.zeros((10, 3), np.float32), meta=np.frombuffer(b"{}", np.uint8))
    return write(d, "ict-facekit.npz", buf.getvalue()[:-30])


@case("model_store", "store_header_name_length_damaged", ModelError, "damaged")
def _(d):
    buf = io.BytesIO()
    meta = {"format": "faceedit-model", "version": 1, "expression_names": [], "masks": []}
    np.savez(buf, neutral=np.zeros((3, 3), np.float32), meta=np.frombuffer(json.dumps(meta).encode(), np.uint8))
    data = bytearray(buf.getvalue())
    data[26:28] = (200).to_bytes(2, "little")  # the first local header's name length: zipfile quotes raw bytes
    return write(d, "ict-facekit.npz", bytes(data))


@case("model_store", "store_other_format", ModelError, "not a faceedit model file")
def _(d):
    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(json.dumps({"format": "other"}).encode(), np.uint8))
    return write(d, "ict-facekit.npz", buf.getvalue())


@case("model_store", "store_missing_arrays", ModelError, "damaged")
def _(d):
    meta = {"format": "faceedit-model", "version": 1, "expression_names": [], "masks": []}
    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), neutral=np.zeros((3, 3), np.float32))
    return write(d, "ict-facekit.npz", buf.getvalue())


@case("model_store", "store_pickled_array", ModelError, "damaged")
def _(d):
    meta = {"format": "faceedit-model", "version": 1, "expression_names": [], "masks": []}
    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
             neutral=np.array([{"a": 1}], dtype=object))
    return write(d, "ict-facekit.npz", buf.getvalue())


# --------------------------------------------------------------------------- evaluation datasets
def _dataset(d: Path, n: int = 2) -> Path:
    root = d / "faces"
    for k in range(n):
        write(root, f"face{k}.png", encoded(noise_rgb(seed=k), "PNG"))
        write(root, f"face{k}.pts", pts_text(ibug_points(k)))
    return root


@case("dataset", "dataset_missing", DatasetError, "does not exist")
def _(d):
    return d / "faces"


@case("dataset", "dataset_is_a_file", DatasetError, "not a folder")
def _(d):
    return write(d, "faces.zip", b"PK")


@case("dataset", "dataset_image_without_pts", DatasetError, "no .pts")
def _(d):
    root = _dataset(d)
    (root / "face1.pts").unlink()
    return root


@case("dataset", "pose_json_not_json", DatasetError, "not a readable json")
def _(d):
    root = _dataset(d)
    write(root, "pose.json", "[{\"name\": \"face0\", ")
    return root


@case("dataset", "pose_json_non_finite", DatasetError, "pose.json")
def _(d):
    root = _dataset(d)
    write(root, "pose.json", '[{"name": "face0", "yaw_deg": NaN, "pitch_deg": 0, "roll_deg": Infinity}]')
    return root


@case("dataset", "pose_json_deep_nesting", DatasetError, "pose.json")
def _(d):
    root = _dataset(d)
    write(root, "pose.json", "[" * 100_000 + "]" * 100_000)
    return root


@case("dataset", "dataset_json_bad_convention", DatasetError, "contour_convention")
def _(d):
    root = _dataset(d)
    write(root, "dataset.json", '{"contour_convention": "2.5d"}')
    return root


# --------------------------------------------------------------------------- identity-eval manifests
def _manifest(d: Path, text: str | bytes, name: str = "manifest.csv") -> Path:
    """``text`` as ``d/name`` beside two small photos ``a.png`` / ``b.png`` (read only by path)."""
    for k, img in enumerate(("a.png", "b.png")):
        write(d, img, encoded(noise_rgb(64, 48, seed=k), "PNG"))
    return write(d, name, text)


GOOD_MANIFEST = "identity,path,role,yaw\nAnn,a.png,gallery,0\nAnn,b.png,probe,30\n"


@case("identity_manifest", "manifest_missing_columns", ManifestError, "lacks the column(s) role")
def _(d):
    return _manifest(d, "identity,path,yaw\nAnn,a.png,0\n")


@case("identity_manifest", "manifest_empty", ManifestError, "header is empty")
def _(d):
    return _manifest(d, b"")


@case("identity_manifest", "manifest_binary_bytes", ManifestError, "cannot be read as utf-8")
def _(d):
    return _manifest(d, encoded(noise_rgb(32, 32), "PNG"))


@case("identity_manifest", "manifest_nul_bytes", ManifestError, "lacks the column(s)")
def _(d):
    return _manifest(d, b"\0" * 64 + b"\n" + b"\0,\0,\0\n")


@case("identity_manifest", "manifest_bad_role", ManifestError, "role 'reference' is not one of gallery, probe")
def _(d):
    return _manifest(d, "identity,path,role\nAnn,a.png,reference\nAnn,b.png,probe\n")


@case("identity_manifest", "manifest_yaw_text", ManifestError, "yaw 'left' is not a number")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace(",30", ",left"))


@case("identity_manifest", "manifest_yaw_nan", ManifestError, "yaw 'nan' is not a finite number")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace(",30", ",nan"))


@case("identity_manifest", "manifest_yaw_inf", ManifestError, "is not a finite number")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace(",30", ",1e400"))


@case("identity_manifest", "manifest_box_text", ManifestError, "face box")
def _(d):
    return _manifest(d, "identity,path,role,face_x,face_y,face_w,face_h\nAnn,a.png,gallery,1,2,x,4\n"
                        "Ann,b.png,probe,,,,\n")


@case("identity_manifest", "manifest_image_missing", ManifestError, "do not exist, first")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace("b.png", "holiday/b.png"))


@case("identity_manifest", "manifest_image_is_a_folder", ManifestError, "a folder, not an image")
def _(d):
    (d / "photos").mkdir()
    return _manifest(d, GOOD_MANIFEST.replace("b.png", "photos"))


@case("identity_manifest", "manifest_image_name_too_long", ManifestError, "do not exist")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace("b.png", "b" * 5000 + ".png"))


@case("identity_manifest", "manifest_image_unknown_user_home", ManifestError, "do not exist")
def _(d):
    return _manifest(d, GOOD_MANIFEST.replace("b.png", "~no-such-user-faceedit/b.png"))


@case("identity_manifest", "manifest_probe_without_gallery", ManifestError, "probes but no gallery photo: Bob")
def _(d):
    return _manifest(d, "identity,path,role\nAnn,a.png,gallery\nBob,b.png,probe\n")


@case("identity_manifest", "manifest_header_only", ManifestError, "has a header but no rows")
def _(d):
    return _manifest(d, "identity,path,role,yaw\r\n")


@case("identity_manifest", "manifest_duplicate_rows", ManifestError, "line 3: the image 'a.png' is listed twice")
def _(d):
    return _manifest(d, "identity,path,role\nAnn,a.png,gallery\nAnn,a.png,gallery\nAnn,b.png,probe\n")


@case("identity_manifest", "manifest_gallery_photo_as_probe", ManifestError, "listed twice (also line 2)")
def _(d):
    return _manifest(d, "identity,path,role\nAnn,a.png,gallery\nAnn,a.png,probe\n")


@case("identity_manifest", "manifest_huge_line", ManifestError, "line 3: not a readable csv row")
def _(d):
    return _manifest(d, GOOD_MANIFEST + "Ann," + "x" * 300_000 + ",probe\n")


@case("identity_manifest", "manifest_huge_role", ManifestError, "is not one of gallery, probe")
def _(d):
    return _manifest(d, GOOD_MANIFEST + "Ann,b.png,\"" + "probe\n" * 5000 + "\"\n")


@case("identity_manifest", "manifest_utf16", ManifestError, "cannot be read as utf-8")
def _(d):
    return _manifest(d, GOOD_MANIFEST.encode("utf-16"))


def _check_bom_quoted(entries, path):
    assert [(e.identity, e.path.name, e.role, e.yaw, e.row) for e in entries] == [
        ("Ann, the elder", "a.png", "gallery", None, 2), ("Ann, the elder", "b.png", "probe", -31.5, 4)]
    assert entries[1].box == (10.0, 12.0, 60.0, 52.0)
    assert all(e.path.parent == path.parent and e.path.is_file() for e in entries)


@case("identity_manifest", "manifest_bom_quoted_valid", None, check=_check_bom_quoted)
def _(d):  # Excel's UTF-8 CSV: a BOM, quoted header and fields, CRLF, a quoted comma, a blank line, extra column
    return _manifest(d, "\ufeff\"identity\",\"path\",\"role\",\"yaw\",face_x,face_y,face_w,face_h,note\r\n"
                        "\"Ann, the elder\",\"a.png\",Gallery,,,,,,\"x\"\r\n\r\n"
                        "\"Ann, the elder\", b.png ,probe,\"-31.5\",10,12,50,40,\r\n".encode("utf-8"))


# --------------------------------------------------------------------------- batch sources
def _batch(d: Path, text: str | bytes, name: str = "list.csv") -> Path:
    """``text`` as ``d/name`` beside two small photos ``a.png`` / ``sub/b.jpg`` and ``a.pts``."""
    write(d, "a.png", encoded(noise_rgb(64, 48, seed=0), "PNG"))
    write(d / "sub", "b.jpg", encoded(noise_rgb(64, 48, seed=1), "JPEG"))
    write(d, "a.pts", pts_text(ibug_points()))
    return write(d, name, text)


GOOD_BATCH = "path,landmarks\na.png,\nsub/b.jpg,a.pts\n"


@case("batch_source", "batch_missing_path_column", BatchError, "needs a column named path or image or photo")
def _(d):
    return _batch(d, "file,landmarks\na.png,\n")


@case("batch_source", "batch_empty", BatchError, "its header has: nothing")
def _(d):
    return _batch(d, b"")


@case("batch_source", "batch_binary_bytes", BatchError, "cannot read the manifest as utf-8")
def _(d):
    return _batch(d, encoded(noise_rgb(32, 32), "PNG"))


@case("batch_source", "batch_header_only", BatchError, "lists no photos")
def _(d):
    return _batch(d, "path,landmarks\r\n\r\n")


@case("batch_source", "batch_photo_missing", BatchError, "first the photo on line 3: ")
def _(d):
    return _batch(d, GOOD_BATCH.replace("sub/b.jpg", "holiday/b.jpg"))


@case("batch_source", "batch_photo_is_a_folder", BatchError, "a folder, not a file")
def _(d):
    return _batch(d, GOOD_BATCH.replace("sub/b.jpg", "sub"))


@case("batch_source", "batch_photo_below_a_file", BatchError, "does not exist")
def _(d):  # unreadable: chmod 000 does not stop root (the tests' user), a path through a file does
    return _batch(d, GOOD_BATCH.replace("sub/b.jpg", "a.png/b.jpg"))


@case("batch_source", "batch_photo_name_too_long", BatchError, "does not exist")
def _(d):
    return _batch(d, GOOD_BATCH.replace("sub/b.jpg", "b" * 5000 + ".jpg"))


@case("batch_source", "batch_photo_unknown_user_home", BatchError, "does not exist")
def _(d):
    return _batch(d, GOOD_BATCH.replace("sub/b.jpg", "~no-such-user-faceedit/b.jpg"))


@case("batch_source", "batch_landmarks_missing", BatchError, "first the landmark file on line 3")
def _(d):
    return _batch(d, GOOD_BATCH.replace("a.pts", "none.pts"))


@case("batch_source", "batch_duplicate_rows", BatchError, "line 3: ./a.png is listed twice (first on line 2)")
def _(d):
    return _batch(d, "path\na.png\n./a.png\n")


@case("batch_source", "batch_extra_cells", BatchError, "first the photo on line 3")
def _(d):  # a row longer than the header (once an AttributeError); its extra cells are ignored
    return _batch(d, "path\na.png,x,y\nmissing.jpg,z\n")


@case("batch_source", "batch_huge_line", BatchError, "line 4: not a readable csv row")
def _(d):
    return _batch(d, GOOD_BATCH + "x" * 300_000 + ".png\n")


def _check_batch_bom_quoted(jobs, path):
    assert [(j.rel, Path(j.photo).name, j.landmarks and Path(j.landmarks).name) for j in jobs] == [
        ("a.png", "a.png", "a.pts"), ("sub/b.jpg", "b.jpg", "a.pts")]
    assert all(Path(j.photo).parent in (path.parent, path.parent / "sub") for j in jobs)


@case("batch_source", "batch_bom_quoted_valid", None, check=_check_batch_bom_quoted)
def _(d):  # Excel's UTF-8 CSV: a BOM, quoted header and fields, CRLF, a blank line, an extra column, short rows
    return _batch(d, "\ufeff\"Path\",\"note\",\"Landmarks\"\r\n\"a.png\",\"x, y\"\r\n\r\n"
                     " sub/b.jpg ,\"two\r\nlines\",\"a.pts\"\r\n".encode("utf-8"))


@case("batch_source", "batch_folder_without_photos", BatchError, "no photos")
def _(d):
    root = d / "holiday"
    write(root, "notes.txt", "no photos here")
    write(root / ".hidden", "x.jpg", encoded(noise_rgb(16, 16), "JPEG"))
    return root


@case("batch_source", "batch_fifo", BatchError, "not a regular file")
def _(d):
    import os

    os.mkfifo(d / "list.csv")
    return d / "list.csv"


# --------------------------------------------------------------------------- readers
def _read_image(path: Path, ctx: Context):
    from faceedit.io.images import load_image

    return load_image(path)


def _read_landmarks(path: Path, ctx: Context):
    from faceedit.io.landmark_files import read_landmarks

    return read_landmarks(path)


def _read_project(path: Path, ctx: Context):
    from faceedit.session import load_project

    return load_project(path, ctx.expression_names or N_EXPR_NAMES)


def _install(path: Path, ctx: Context):
    from faceedit.model.install import install_model

    return install_model(path, dest=ctx.installed)


def _read_store(path: Path, ctx: Context):
    from faceedit.model.store import load_model

    return load_model(path)


def _read_dataset(path: Path, ctx: Context):
    from faceedit.evaluation.dataset import load_dataset

    return load_dataset(path)


def _read_identity_manifest(path: Path, ctx: Context):
    return read_manifest(path)


def _read_batch_source(path: Path, ctx: Context):
    from faceedit.batch import read_source

    return read_source(path)


def _read_wrinkle_table(path: Path, ctx: Context):
    from faceedit.wrinkles.table import WrinkleTable

    with WrinkleTable.open(path) as t:
        rows = t.rows()
        for r in rows:
            t.patch(r.id)
            t.neutral_patch(r.id)
        for region in t.regions():
            for e in t.expressions():
                t.features(region, e, included_only=False)
        return len(rows)


def _wrinkle_table(folder: Path, name: str = "wrinkles.sqlite", rows: int = 2) -> Path:
    """A good wrinkle table with ``rows`` photos of one region each (noise patches)."""
    from faceedit.wrinkles.table import SourcePhoto, WrinkleTable, now_iso

    path = folder / name
    with WrinkleTable.open(path, create=True) as t:
        for k in range(rows):
            patch = noise_rgb(48, 64, seed=k)
            t.add_photo(SourcePhoto(f"{k:064x}", f"/photos/{k}_smiling.jpg", str(k), "smiling", "{}", now_iso()),
                        {"glabella": (patch, patch, np.arange(8, dtype=np.float32))})
    return path


def _sql(path: Path, *statements: str) -> Path:
    import sqlite3

    c = sqlite3.connect(path)
    with c:
        for st in statements:
            c.execute(st)
    c.close()
    return path


def _two_rows(n, path):
    assert n == 2, f"{path}: 2 rows expected, read {n}"


@case("wrinkle_table", "good_table", None, check=_two_rows)
def _wt_good(folder):
    return _wrinkle_table(folder)


@case("wrinkle_table", "text_as_sqlite", TableError, "not a wrinkle table")
def _wt_text(folder):
    p = folder / "table.sqlite"
    p.write_text("person,expression,region\n1,smiling,glabella\n")
    return p


@case("wrinkle_table", "empty_file", TableError, "empty file")
def _wt_empty(folder):
    p = folder / "table.sqlite"
    p.write_bytes(b"")
    return p


@case("wrinkle_table", "photo_as_sqlite", TableError, "not a wrinkle table")
def _wt_photo(folder):
    p = folder / "table.sqlite"
    Image.fromarray(noise_rgb()).save(p, format="JPEG")
    return p


@case("wrinkle_table", "other_sqlite", TableError, "not a faceedit wrinkle table")
def _wt_other(folder):
    return _sql(folder / "contacts.sqlite", "CREATE TABLE people (name TEXT, phone TEXT)")


@case("wrinkle_table", "newer_schema", TableError, "newer faceedit")
def _wt_newer(folder):
    return _sql(_wrinkle_table(folder), "UPDATE meta SET value = '99' WHERE key = 'schema_version'")


@case("wrinkle_table", "missing_rows_table", TableError, "damaged")
def _wt_norows(folder):
    return _sql(_wrinkle_table(folder), "DROP TABLE rows")


@case("wrinkle_table", "truncated", TableError, "wrinkles.sqlite")
def _wt_truncated(folder):
    p = _wrinkle_table(folder, rows=40)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    return p


@case("wrinkle_table", "patch_not_png", TableError, "patch image is damaged")
def _wt_badpatch(folder):
    return _sql(_wrinkle_table(folder), "UPDATE rows SET patch = X'00010203' WHERE id = 1")


@case("wrinkle_table", "patch_of_wrong_type", TableError, "patch image is damaged")
def _wt_textpatch(folder):
    return _sql(_wrinkle_table(folder), "UPDATE rows SET patch = 'a text' WHERE id = 2")


@case("wrinkle_table", "features_of_wrong_length", TableError, "differ in length")
def _wt_badfeatures(folder):
    return _sql(_wrinkle_table(folder), "UPDATE rows SET features = X'0000803F00' WHERE id = 1")


@case("wrinkle_table", "folder_as_table", TableError, "folder")
def _wt_folder(folder):
    p = folder / "table.sqlite"
    p.mkdir()
    return p


READERS: dict[str, Callable[[Path, Context], Any]] = {
    "image": _read_image,
    "landmarks": _read_landmarks,
    "project": _read_project,
    "model_install": _install,
    "model_store": _read_store,
    "dataset": _read_dataset,
    "identity_manifest": _read_identity_manifest,
    "batch_source": _read_batch_source,
    "wrinkle_table": _read_wrinkle_table,
}

#: readers arriving on other branches or in later issues: add a reader above and cases when they land
PENDING: dict[str, str] = {}


def build_all(out: Path) -> list[tuple[Case, Path]]:
    """Write every case to ``out/<reader>/<case>/`` -> [(case, input path)]."""
    made = []
    for c in CASES:
        folder = out / c.reader / c.name
        folder.mkdir(parents=True, exist_ok=True)
        made.append((c, c.build(folder)))
    return made


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/corpus/make_corpus.py OUT_FOLDER")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ for datapaths
    for c, p in build_all(Path(sys.argv[1])):
        print(f"{c.reader:14s} {c.name:36s} {p}")
