"""Image loading and saving (faceedit.io.images) on real photos from ../shared."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image, ImageOps

from datapaths import shared_path
from faceedit.errors import ImageError
from faceedit.io.images import MAX_PIXELS, MIN_SIDE, load_image, save_image

FIXTURES = ("breakingbad", "einstein", "takeo", "lfpw_image_0010")


def fixture_jpg(name: str = "takeo"):
    return shared_path("data", "fixtures", f"{name}.jpg")


def pil_rgb(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


# --------------------------------------------------------------------------- plain photos


@pytest.mark.parametrize("name", FIXTURES)
def test_fixture_photos_load_as_rgb(name):
    path = fixture_jpg(name)
    img = load_image(path)
    expected = pil_rgb(path)
    assert img.rgb.dtype == np.uint8 and img.rgb.ndim == 3 and img.rgb.shape[2] == 3
    assert img.rgb.flags.c_contiguous
    np.testing.assert_array_equal(img.rgb, expected)
    assert (img.format, img.mode, img.bit_depth) == ("JPEG", "RGB", 8)
    assert img.exif_orientation == 1 and not img.orientation_applied and not img.had_alpha
    assert img.size == (expected.shape[1], expected.shape[0]) == img.stored_size
    assert img.path == path


def test_grey_png_becomes_three_equal_channels():
    path = shared_path("data", "yale", "subject01.normal.png")
    img = load_image(path)
    with Image.open(path) as im:
        assert im.mode == "L"
        grey = np.asarray(im)
    assert img.rgb.shape == (243, 320, 3)
    for c in range(3):
        np.testing.assert_array_equal(img.rgb[:, :, c], grey)
    assert img.mode == "L" and img.bit_depth == 8


# --------------------------------------------------------------------------- EXIF orientation


def _transverse(a: np.ndarray) -> np.ndarray:
    """Mirror across the anti-diagonal: out[i, j] = a[H-1-j, W-1-i] (independent of the code)."""
    h, w = a.shape[:2]
    i, j = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
    return a[h - 1 - j, w - 1 - i]


# what to *store* so that a viewer honouring the tag shows the upright photo (EXIF 2.3, 4.6.4)
STORED = {
    1: lambda a: a,
    2: lambda a: a[:, ::-1],                      # shown mirrored back
    3: lambda a: a[::-1, ::-1],                   # shown rotated 180
    4: lambda a: a[::-1],                         # shown flipped back
    5: lambda a: np.transpose(a, (1, 0, 2)),      # shown transposed back
    6: lambda a: np.rot90(a, 1),                  # stored 90 CCW, shown rotated 90 CW
    7: _transverse,
    8: lambda a: np.rot90(a, -1),                 # stored 90 CW, shown rotated 90 CCW
}


def _write_with_orientation(path, pixels, orientation, **kw):
    exif = Image.Exif()
    exif[0x0112] = orientation
    Image.fromarray(np.ascontiguousarray(pixels)).save(path, exif=exif, **kw)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_gives_the_upright_photo(tmp_path, orientation):
    upright = pil_rgb(fixture_jpg("takeo"))  # 150 x 225: not square, so rotations show
    path = tmp_path / f"o{orientation}.png"
    _write_with_orientation(path, STORED[orientation](upright), orientation)
    img = load_image(path)
    np.testing.assert_array_equal(img.rgb, upright)
    assert img.exif_orientation == orientation
    assert img.orientation_applied == (orientation != 1)
    stored_h, stored_w = STORED[orientation](upright).shape[:2]
    assert img.stored_size == (stored_w, stored_h)
    # and Pillow's own implementation agrees
    with Image.open(path) as im:
        np.testing.assert_array_equal(img.rgb, np.asarray(ImageOps.exif_transpose(im).convert("RGB")))


def test_exif_orientation_on_a_jpeg(tmp_path):
    """A phone-style JPEG stored sideways (orientation 6)."""
    upright = pil_rgb(fixture_jpg("lfpw_image_0010"))
    path = tmp_path / "phone.jpg"
    _write_with_orientation(path, STORED[6](upright), 6, quality=95)
    img = load_image(path)
    assert img.rgb.shape == upright.shape and img.orientation_applied
    diff = np.abs(img.rgb.astype(int) - upright.astype(int))
    assert diff.mean() < 2.0  # only JPEG re-compression noise


# --------------------------------------------------------------------------- alpha, palette, CMYK


def test_alpha_is_composited_on_white(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    h, w = rgb.shape[:2]
    alpha = np.tile(np.linspace(0, 255, w).round().astype(np.uint8), (h, 1))  # 0 left .. 255 right
    path = tmp_path / "rgba.png"
    Image.fromarray(np.dstack([rgb, alpha]), "RGBA").save(path)
    img = load_image(path)
    a = alpha[:, :, None] / 255.0
    expected = rgb * a + 255 * (1 - a)
    assert img.had_alpha and img.mode == "RGBA"
    assert np.abs(img.rgb - expected).max() <= 0.5 + 1e-9
    assert (img.rgb[:, 0] == 255).all()            # fully transparent column: white
    np.testing.assert_array_equal(img.rgb[:, -1], rgb[:, -1])  # opaque column: unchanged


def test_grey_with_alpha(tmp_path):
    grey = pil_rgb(fixture_jpg("takeo"))[:, :, 1]
    alpha = np.full_like(grey, 128)
    path = tmp_path / "la.png"
    Image.fromarray(np.dstack([grey, alpha]), "LA").save(path)
    img = load_image(path)
    expected = grey * (128 / 255) + 255 * (127 / 255)
    assert img.had_alpha
    assert np.abs(img.rgb[:, :, 0] - expected).max() <= 0.5 + 1e-9
    assert (img.rgb[:, :, 0] == img.rgb[:, :, 2]).all()


def test_palette_image(tmp_path):
    with Image.open(fixture_jpg("takeo")) as im:
        pal = im.convert("RGB").quantize(64)
    path = tmp_path / "pal.png"
    pal.save(path)
    img = load_image(path)
    assert img.mode == "P" and not img.had_alpha
    np.testing.assert_array_equal(img.rgb, np.asarray(pal.convert("RGB")))


def test_palette_transparency_becomes_white(tmp_path):
    with Image.open(fixture_jpg("takeo")) as im:
        pal = im.convert("RGB").quantize(64)
    index = np.asarray(pal)
    clear = int(index[0, 0])
    path = tmp_path / "pal_t.png"
    pal.save(path, transparency=clear)
    img = load_image(path)
    assert img.had_alpha
    assert (img.rgb[index == clear] == 255).all()
    keep = index != clear
    np.testing.assert_array_equal(img.rgb[keep], np.asarray(pal.convert("RGB"))[keep])


def test_cmyk_jpeg(tmp_path):
    with Image.open(fixture_jpg("takeo")) as im:
        rgb = np.asarray(im.convert("RGB"))
        cmyk = im.convert("CMYK")
    path = tmp_path / "cmyk.jpg"
    cmyk.save(path, quality=95)
    img = load_image(path)
    assert img.mode == "CMYK" and img.rgb.shape == rgb.shape
    assert np.abs(img.rgb.astype(int) - rgb.astype(int)).mean() < 3.0


# --------------------------------------------------------------------------- 16 bits


def _to16(v8: np.ndarray) -> np.ndarray:
    return v8.astype(np.uint16) * 257  # 255 -> 65535: exactly v8 * 65535 / 255


def test_16bit_rgb_png_is_scaled_not_truncated(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    rng = np.random.default_rng(0)
    # v8 * 257 plus noise of at most +-100 / 65535 (< 0.39 of an 8-bit step): rounds back to v8.
    # Keeping the low byte, or the high byte (>> 8, which drops a step when the noise is negative),
    # would not.
    noise = rng.integers(-100, 101, rgb.shape)
    v16 = np.clip(_to16(rgb).astype(np.int64) + noise, 0, 65535).astype(np.uint16)
    path = tmp_path / "c16.png"
    assert cv2.imwrite(str(path), v16[:, :, ::-1])  # OpenCV writes BGR
    img = load_image(path)
    assert img.bit_depth == 16 and img.rgb.dtype == np.uint8
    np.testing.assert_array_equal(img.rgb, rgb)
    # Pillow alone would have given the high byte
    with Image.open(path) as im:
        assert (np.asarray(im.convert("RGB")) != rgb).any()


def test_16bit_grey_png(tmp_path):
    grey = np.asarray(Image.open(shared_path("data", "yale", "subject02.happy.png")))
    path = tmp_path / "g16.png"
    assert cv2.imwrite(str(path), _to16(grey))
    img = load_image(path)
    assert img.bit_depth == 16 and img.mode.startswith("I;16")
    for c in range(3):
        np.testing.assert_array_equal(img.rgb[:, :, c], grey)


def test_16bit_rgba_png(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    alpha = np.full(rgb.shape[:2], 65535, np.uint16)
    alpha[:, : rgb.shape[1] // 2] = 0
    path = tmp_path / "a16.png"
    assert cv2.imwrite(str(path), np.dstack([_to16(rgb)[:, :, ::-1], alpha]))
    img = load_image(path)
    assert img.bit_depth == 16 and img.had_alpha
    half = rgb.shape[1] // 2
    assert (img.rgb[:, :half] == 255).all()
    np.testing.assert_array_equal(img.rgb[:, half:], rgb[:, half:])


def test_16bit_tiff(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    path = tmp_path / "c16.tif"
    assert cv2.imwrite(str(path), _to16(rgb)[:, :, ::-1])
    img = load_image(path)
    assert img.format == "TIFF" and img.bit_depth == 16
    np.testing.assert_array_equal(img.rgb, rgb)


# --------------------------------------------------------------------------- refused files


def test_missing_file(tmp_path):
    with pytest.raises(ImageError, match="no such file"):
        load_image(tmp_path / "nope.jpg")


def test_directory(tmp_path):
    with pytest.raises(ImageError, match="is a folder"):
        load_image(tmp_path)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.png"
    p.write_bytes(b"")
    with pytest.raises(ImageError, match="empty"):
        load_image(p)


def test_text_file_named_jpg(tmp_path):
    p = tmp_path / "notes.jpg"
    p.write_text("these are my holiday notes, not a photo\n" * 20)
    with pytest.raises(ImageError, match=r"not an image.*\.jpg"):
        load_image(p)


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_truncated_jpeg(tmp_path, fraction):
    data = fixture_jpg("lfpw_image_0010").read_bytes()
    p = tmp_path / "cut.jpg"
    p.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(ImageError, match="truncated"):
        load_image(p)


def test_truncated_png(tmp_path):
    src = tmp_path / "full.png"
    Image.open(fixture_jpg("takeo")).save(src)
    data = src.read_bytes()
    p = tmp_path / "cut.png"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageError, match="damaged|truncated"):
        load_image(p)


def test_jpeg_with_a_garbage_body(tmp_path):
    data = bytearray(fixture_jpg("takeo").read_bytes())
    p = tmp_path / "garbage.jpg"
    p.write_bytes(bytes(data[:4]) + bytes(len(data) - 4))  # JPEG signature, then zeros
    with pytest.raises(ImageError):
        load_image(p)


def test_too_small(tmp_path):
    p = tmp_path / "tiny.png"
    Image.fromarray(pil_rgb(fixture_jpg("takeo"))[:30, :35]).save(p)
    with pytest.raises(ImageError) as err:
        load_image(p)
    assert "35x30" in str(err.value) and f"{MIN_SIDE}x{MIN_SIDE}" in str(err.value)


def _png_header_only(path, width, height):
    """A PNG whose header claims width x height, with a tiny (invalid) body: a bomb
    must be refused from the header, before any decoding."""
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))


@pytest.mark.parametrize("size", [(12000, 9000), (60000, 60000), (30000, 7000)])
def test_decompression_bomb_is_refused_from_the_header(tmp_path, size):
    assert size[0] * size[1] > MAX_PIXELS
    p = tmp_path / "bomb.png"
    _png_header_only(p, *size)
    with pytest.raises(ImageError) as err:
        load_image(p)
    msg = str(err.value)
    assert f"{MAX_PIXELS // 1_000_000}-megapixel limit" in msg and str(p) in msg
    # one message, ours: the size, and the size to downscale to; not Pillow's "DOS attack" text
    assert f"{size[0]}x{size[1]} px" in msg and "Downscale it to at most" in msg
    assert "DOS" not in msg and "exceeds limit of" not in msg
    w, h = (int(v) for v in msg.split("at most ")[1].split(" px")[0].split("x"))
    assert w * h <= MAX_PIXELS and w * h > 0.99 * MAX_PIXELS and abs(w / h - size[0] / size[1]) < 0.01


# --------------------------------------------------------------------------- saving


def test_save_png_round_trip(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    p = save_image(tmp_path / "out.png", rgb)
    np.testing.assert_array_equal(load_image(p).rgb, rgb)
    assert [f.name for f in tmp_path.iterdir()] == ["out.png"]  # no temporary left


def test_save_jpeg_and_grey(tmp_path):
    rgb = pil_rgb(fixture_jpg("takeo"))
    p = save_image(tmp_path / "out.jpg", rgb, quality=95)
    assert np.abs(load_image(p).rgb.astype(int) - rgb).mean() < 2.0
    g = save_image(tmp_path / "grey.png", rgb[:, :, 0])
    np.testing.assert_array_equal(load_image(g).rgb[:, :, 2], rgb[:, :, 0])


def test_save_replaces_atomically_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    rgb = pil_rgb(fixture_jpg("takeo"))
    target = save_image(tmp_path / "out.png", rgb)
    before = target.read_bytes()

    def broken_save(self, fp, *args, **kwargs):
        fp.write(b"\x89PNG half an image")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(ImageError, match="disk full"):
        save_image(target, rgb[::-1])
    assert target.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["out.png"]


@pytest.mark.parametrize(
    "name, array",
    [
        ("out.xyz", np.zeros((50, 50, 3), np.uint8)),
        ("out.png", np.zeros((50, 50, 3), np.float32)),
        ("out.jpg", np.zeros((50, 50, 4), np.uint8)),  # RGBA needs a format with alpha
        ("out.png", np.zeros((50, 50, 5), np.uint8)),
    ],
)
def test_save_refuses_bad_input(tmp_path, name, array):
    with pytest.raises(ImageError):
        save_image(tmp_path / name, array)


def test_save_into_a_missing_folder(tmp_path):
    with pytest.raises(ImageError, match="does not exist"):
        save_image(tmp_path / "no" / "such" / "out.png", np.zeros((50, 50, 3), np.uint8))


def _insert_png_chunk(data: bytes, kind: bytes, body: bytes) -> bytes:
    """``data`` (a PNG) with a chunk added right after IHDR."""
    end_of_ihdr = 8 + 4 + 4 + 13 + 4
    chunk = struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    return data[:end_of_ihdr] + chunk + data[end_of_ihdr:]


def test_16bit_png_with_exif_orientation(tmp_path):
    """The OpenCV 16-bit path must apply the EXIF orientation once (OpenCV itself ignores it)."""
    upright = pil_rgb(fixture_jpg("takeo"))
    src = tmp_path / "plain16.png"
    assert cv2.imwrite(str(src), _to16(STORED[6](upright))[:, :, ::-1])
    exif = Image.Exif()
    exif[0x0112] = 6
    path = tmp_path / "rotated16.png"
    path.write_bytes(_insert_png_chunk(src.read_bytes(), b"eXIf", exif.tobytes()))
    img = load_image(path)
    assert img.bit_depth == 16 and img.exif_orientation == 6 and img.orientation_applied
    np.testing.assert_array_equal(img.rgb, upright)


def test_16bit_pgm(tmp_path):
    grey = np.asarray(Image.open(shared_path("data", "yale", "subject04.sad.png")))
    path = tmp_path / "g16.pgm"
    assert cv2.imwrite(str(path), _to16(grey))
    img = load_image(path)
    np.testing.assert_array_equal(img.rgb[:, :, 1], grey)


def test_save_rgba_png_keeps_alpha(tmp_path):
    rgba = np.zeros((40, 50, 4), np.uint8)
    rgba[10:20, 5:30] = (200, 100, 50, 255)
    path = save_image(tmp_path / "a.png", rgba)
    with Image.open(path) as im:
        assert im.mode == "RGBA"
        np.testing.assert_array_equal(np.asarray(im), rgba)
