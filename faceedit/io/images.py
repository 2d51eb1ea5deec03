"""Reading and writing photos.

``load_image(path)`` gives an upright ``(H, W, 3) uint8`` RGB array whatever the
file holds, or raises :class:`~faceedit.errors.ImageError` with a message for the
user.  What it does to the pixels, deliberately:

* **EXIF orientation** (tag 0x0112, values 1-8) is applied, so the array is the
  photo as a viewer shows it.  ``LoadedImage.exif_orientation`` keeps the tag.
* **Grey** (``L``, 1-bit ``1``) is repeated into the three channels.
* **Palette** (``P``) is expanded through its palette.
* **Alpha** (``RGBA``, ``LA``, ``PA``, a palette or ``tRNS`` transparency) is
  composited on **white**: ``out = a * rgb + (1 - a) * 255``.  A transparent
  background then looks like paper, never like black, which would turn a cut-out
  portrait's outline into a strong edge for the face detector.
* **16 bits per sample** (PNG, TIFF) is decoded with OpenCV
  (``cv2.IMREAD_UNCHANGED``: Pillow silently keeps only the high byte of 16-bit
  RGB) and scaled, not truncated: ``v8 = round(v16 * 255 / 65535)``.
* CMYK, YCbCr, LAB and HSV are converted to RGB by Pillow.  Multi-frame files
  (GIF, TIFF) give their first frame.

Refused with ImageError: a missing file, a folder, an empty file, a file whose
content is not an image (whatever its name), a damaged or truncated image, an image
smaller than ``MIN_SIDE`` px on a side (too small to hold a face), and an image of
more than ``MAX_PIXELS`` pixels (a guard against decompression bombs, checked from
the header before anything is decoded).

``save_image(path, rgb)`` writes atomically: a temporary file in the same folder,
then a rename, so a crash never leaves half an image under the final name.
"""

from __future__ import annotations

import math
import os
import re
import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from faceedit.errors import ImageError
from faceedit.io.atomic import atomic_write

#: smallest accepted width and height in px (the detector needs a face >= ~20 px)
MIN_SIDE = 40
#: largest accepted image, in pixels (100 megapixels, e.g. 12000 x 8333); bigger files are
#: refused before decoding (decompression-bomb guard; 100 MP of RGB is 300 MB of memory)
MAX_PIXELS = 100_000_000

#: file extensions save_image writes, and the Pillow format used
SAVE_FORMATS = {
    ".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".bmp": "BMP",
    ".tif": "TIFF", ".tiff": "TIFF", ".webp": "WEBP",
}
_IMAGE_SUFFIXES = set(SAVE_FORMATS) | {".gif", ".jp2", ".ppm", ".pgm", ".pbm", ".ico", ".heic", ".avif"}
_EXIF_ORIENTATION = 0x0112


@dataclass(frozen=True, eq=False)
class LoadedImage:
    """A photo as loaded: upright 8-bit RGB pixels plus what the file held.

    ``rgb``: ``(H, W, 3) uint8``, C-contiguous, after EXIF orientation.
    ``mode``: the Pillow mode of the file (``"RGB"``, ``"L"``, ``"P"``, ``"RGBA"``,
    ``"I;16"``, ``"CMYK"``...; 16-bit colour PNGs report ``"RGB"``/``"RGBA"`` with
    ``bit_depth == 16``).  ``bit_depth``: bits per sample in the file (1, 2, 4, 8, 16).
    ``had_alpha``: the file had transparency (composited on white).
    ``exif_orientation``: the EXIF tag value (1 when absent), ``orientation_applied``:
    whether the pixels were flipped/rotated for it.  ``stored_size``: ``(width, height)``
    as stored in the file, before orientation.
    """

    rgb: np.ndarray
    path: Path | None
    format: str
    mode: str
    bit_depth: int
    had_alpha: bool = False
    exif_orientation: int = 1
    orientation_applied: bool = False
    stored_size: tuple[int, int] = field(default=(0, 0))

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in px of the upright image."""
        return self.width, self.height


# --------------------------------------------------------------------------- loading


def load_image(path: str | os.PathLike) -> LoadedImage:
    """Read an image file -> :class:`LoadedImage` (upright ``(H, W, 3) uint8`` RGB).

    Raises ImageError (missing, folder, empty, not an image, damaged, too small,
    too large); see the module docstring for the conversions.
    """
    path = Path(path).expanduser()
    _check_file(path)
    with warnings.catch_warnings():
        # our own MAX_PIXELS check replaces Pillow's bomb warning
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            im = Image.open(path)
        except UnidentifiedImageError:
            raise ImageError(_not_an_image(path)) from None
        except Image.DecompressionBombError as exc:
            # Pillow's own guard (at twice its limit) fired before ours: same message as ours
            raise ImageError(_too_large(path, _header_size(path), str(exc))) from None
        except (OSError, SyntaxError, ValueError, EOFError) as exc:
            raise ImageError(f"{path} could not be read as an image: {exc}") from None
        with im:
            fmt = im.format or "unknown"
            _check_size(path, im.size)
            depth = _bit_depth(path, im)
            orientation = _orientation(path, im)
            if depth > 8 and fmt in ("PNG", "TIFF"):
                rgb, had_alpha = _decode_16bit(path, fmt)
            else:
                rgb, had_alpha = _decode_pillow(path, im, fmt)
            mode, stored = im.mode, im.size
    if rgb.shape[:2] != (stored[1], stored[0]):
        raise ImageError(f"{path}: decoded {rgb.shape[1]}x{rgb.shape[0]} px but the header says "
                         f"{stored[0]}x{stored[1]}; the file is damaged")
    applied = orientation in range(2, 9)
    if applied:
        rgb = apply_exif_orientation(rgb, orientation)
    return LoadedImage(
        rgb=np.ascontiguousarray(rgb), path=path, format=fmt, mode=mode, bit_depth=depth,
        had_alpha=had_alpha, exif_orientation=orientation, orientation_applied=applied,
        stored_size=(int(stored[0]), int(stored[1])),
    )


def apply_exif_orientation(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """Turn ``pixels`` ``(H, W, ...)`` as stored into the upright view for an EXIF
    orientation tag (1-8; other values leave it unchanged).  Returns a view."""
    a = pixels
    if orientation == 2:
        return a[:, ::-1]  # mirrored left-right
    if orientation == 3:
        return a[::-1, ::-1]  # rotated 180
    if orientation == 4:
        return a[::-1]  # mirrored top-bottom
    if orientation == 5:
        return a.swapaxes(0, 1)  # transpose (mirror + rotate 270 CW)
    if orientation == 6:
        return np.rot90(a, -1)  # stored rotated 90 CCW: turn 90 clockwise
    if orientation == 7:
        return np.rot90(a, 2).swapaxes(0, 1)  # transverse (mirror + rotate 90 CW)
    if orientation == 8:
        return np.rot90(a, 1)  # stored rotated 90 CW: turn 90 counter-clockwise
    return a


def _check_file(path: Path) -> None:
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ImageError(f"{path}: no such file") from None
    except PermissionError:
        raise ImageError(f"{path}: permission denied") from None
    except OSError as exc:
        raise ImageError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if path.is_dir():
        raise ImageError(f"{path} is a folder, not an image file")
    if st.st_size == 0:
        raise ImageError(f"{path} is empty (0 bytes), not an image")
    if not os.access(path, os.R_OK):
        raise ImageError(f"{path}: permission denied")


def _not_an_image(path: Path) -> str:
    msg = f"{path} is not an image FaceEdit can read (its content is not a known image format"
    if path.suffix.lower() in _IMAGE_SUFFIXES:
        msg += f", although its name ends in {path.suffix}"
    return msg + ")"


def _check_size(path: Path, size: tuple[int, int]) -> None:
    w, h = int(size[0]), int(size[1])
    if w * h > MAX_PIXELS:
        raise ImageError(_too_large(path, (w, h)))
    if min(w, h) < MIN_SIDE:
        raise ImageError(
            f"{path} is only {w}x{h} px, too small to hold a face: FaceEdit needs at least "
            f"{MIN_SIDE}x{MIN_SIDE} px"
        )


def _too_large(path: Path, size: tuple[int, int] | None, pillow_message: str = "") -> str:
    """The message for an image over ``MAX_PIXELS``: its size and the size to downscale it to."""
    limit = f"FaceEdit's {MAX_PIXELS / 1e6:.0f}-megapixel limit"
    if size is None:  # the header could not be read again: Pillow's message has the pixel count
        found = re.search(r"\((\d+) pixels\)", pillow_message)
        mp = f" ({int(found.group(1)) / 1e6:.0f} megapixels)" if found else ""
        return (f"{path} is too large{mp}: it exceeds {limit}. Downscale it and open "
                "the smaller copy")
    w, h = size
    s = math.sqrt(MAX_PIXELS / (w * h))
    return (f"{path} is {w}x{h} px ({w * h / 1e6:.0f} megapixels), more than {limit}. "
            f"Downscale it to at most {math.floor(w * s + 1e-6)}x{math.floor(h * s + 1e-6)} px and open the smaller copy")


def _header_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` from the file's header through Pillow's format plugins, without
    Pillow's decompression-bomb check (which ``Image.open`` applies); None if none reads it."""
    Image.init()
    try:
        with open(path, "rb") as fp:
            prefix = fp.read(16)
            for fmt in Image.ID:
                factory, accept = Image.OPEN[fmt]
                if accept is not None and not accept(prefix):
                    continue
                fp.seek(0)
                try:
                    im = factory(fp, str(path))
                except (OSError, SyntaxError, ValueError, EOFError, IndexError, TypeError, struct.error):
                    continue
                return int(im.size[0]), int(im.size[1])
    except OSError:
        return None
    return None


def _bit_depth(path: Path, im: Image.Image) -> int:
    """Bits per sample in the file (PNG from its IHDR chunk, TIFF from BitsPerSample)."""
    if im.format == "PNG":
        with open(path, "rb") as f:
            head = f.read(26)
        if len(head) == 26 and head[12:16] == b"IHDR":
            return int(head[24])
    if im.format == "TIFF":
        bits = getattr(im, "tag_v2", {}).get(258)
        if bits:
            return int(max(bits) if isinstance(bits, tuple) else bits)
    if im.mode.startswith("I;16"):
        return 16
    if im.mode == "1":
        return 1
    if im.mode == "I" and im.format == "PPM":
        return 16
    if im.mode in ("I", "F"):
        return 32
    return 8


def _orientation(path: Path, im: Image.Image) -> int:
    try:
        value = im.getexif().get(_EXIF_ORIENTATION, 1)
        return int(value) if isinstance(value, int) else 1
    except (OSError, SyntaxError, ValueError, EOFError, zlib.error, TypeError) as exc:
        raise ImageError(f"{path} is a damaged {im.format} file ({exc})") from None


def _decode_pillow(path: Path, im: Image.Image, fmt: str) -> tuple[np.ndarray, bool]:
    """8-bit (or less) pixels through Pillow -> ``((H,W,3) uint8, had_alpha)``."""
    try:
        im.load()
    except (OSError, SyntaxError, ValueError, EOFError, zlib.error, MemoryError) as exc:
        raise ImageError(f"{path} is a damaged or truncated {fmt} file ({exc})") from None
    mode = im.mode
    if mode.startswith("I;16") or (mode == "I" and fmt == "PPM"):
        # 16-bit grey not read through OpenCV (JPEG 2000, PGM: Pillow gives PGM as "I" scaled to 0-65535)
        grey = np.asarray(im).astype(np.float64) * (255.0 / 65535.0)
        return np.repeat(_to_uint8(grey)[:, :, None], 3, axis=2), False
    if mode in ("I", "F") or mode.startswith("I;"):
        raise ImageError(
            f"{path} holds {mode!r} samples ({'floating point' if mode == 'F' else 'wide integer'}), "
            "which FaceEdit does not read; save it as an 8- or 16-bit PNG or a JPEG"
        )
    has_alpha = mode in ("RGBA", "RGBa", "LA", "La", "PA") or "transparency" in im.info
    try:
        if has_alpha:
            rgba = np.asarray(im.convert("RGBA"))
            return _composite_on_white(rgba[..., :3], rgba[..., 3], 255), True
        return np.asarray(im.convert("RGB")), False
    except (OSError, ValueError) as exc:
        raise ImageError(f"{path}: cannot convert its {mode!r} pixels to RGB ({exc})") from None


def _decode_16bit(path: Path, fmt: str) -> tuple[np.ndarray, bool]:
    """16-bit PNG/TIFF through OpenCV, scaled to 8 bits -> ``((H,W,3) uint8, had_alpha)``."""
    import cv2

    buf = np.fromfile(str(path), dtype=np.uint8)
    a = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)  # keeps 16 bits; ignores EXIF orientation
    if a is None:
        raise ImageError(f"{path} is a damaged or truncated 16-bit {fmt} file")
    peak = float(np.iinfo(a.dtype).max) if a.dtype.kind == "u" else 1.0
    if a.ndim == 2:
        a = a[:, :, None]
    channels = a.shape[2]
    if channels == 1:
        rgb, alpha = np.repeat(a, 3, axis=2), None
    elif channels == 2:  # grey + alpha
        rgb, alpha = np.repeat(a[:, :, :1], 3, axis=2), a[:, :, 1]
    elif channels == 3:
        rgb, alpha = a[:, :, ::-1], None
    elif channels == 4:
        rgb, alpha = a[:, :, 2::-1], a[:, :, 3]
    else:
        raise ImageError(f"{path} has {channels} channels; FaceEdit reads grey, RGB and RGBA")
    if alpha is not None:
        return _composite_on_white(rgb, alpha, peak), True
    return _to_uint8(rgb.astype(np.float64) * (255.0 / peak)), False


def _composite_on_white(rgb: np.ndarray, alpha: np.ndarray, peak: float) -> np.ndarray:
    """``rgb (H,W,3)`` and ``alpha (H,W)``, both in ``[0, peak]`` -> ``(H,W,3) uint8`` on white."""
    a = alpha.astype(np.float64)[:, :, None] / peak
    out = rgb.astype(np.float64) * (255.0 / peak) * a + 255.0 * (1.0 - a)
    return _to_uint8(out)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- saving


def image_format_for(path: str | os.PathLike) -> str:
    """The Pillow format ``save_image`` uses for ``path``'s extension; ImageError if none."""
    suffix = Path(path).suffix.lower()
    try:
        return SAVE_FORMATS[suffix]
    except KeyError:
        known = ", ".join(sorted(SAVE_FORMATS))
        raise ImageError(
            f"{path}: cannot write images with extension {suffix or '(none)'!r}; use one of {known}"
        ) from None


def save_image(path: str | os.PathLike, rgb: np.ndarray, quality: int = 95) -> Path:
    """Write ``rgb`` (``(H, W, 3)``, RGBA ``(H, W, 4)`` or grey ``(H, W)``, uint8) to ``path`` atomically.

    The format follows the extension (``SAVE_FORMATS``); ``quality`` is for JPEG/WebP.
    RGBA needs a format with alpha (PNG, TIFF, WebP).
    The folder must exist.  Raises ImageError for an unknown extension, a missing
    folder, a wrong array, or a write failure (the old file, if any, is kept).
    """
    path = Path(path).expanduser()
    fmt = image_format_for(path)
    arr = np.asarray(rgb)
    if arr.dtype != np.uint8 or not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise ImageError(
            f"cannot save {path}: expected a (H, W, 3), (H, W, 4) or (H, W) uint8 array, got "
            f"{arr.shape} {arr.dtype}"
        )
    if arr.ndim == 3 and arr.shape[2] == 4 and fmt not in ("PNG", "TIFF", "WEBP"):
        raise ImageError(f"cannot save {path}: a {fmt} file has no transparency; write a .png (or .tif, .webp)")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ImageError(f"cannot save {path}: the image is empty ({arr.shape})")
    folder = path.parent
    if not folder.is_dir():
        raise ImageError(f"cannot save {path}: the folder {folder} does not exist")
    options = {"quality": int(quality)} if fmt in ("JPEG", "WEBP") else {}
    try:
        with atomic_write(path, "wb") as f:
            Image.fromarray(np.ascontiguousarray(arr)).save(f, format=fmt, **options)
    except OSError as exc:
        raise ImageError(f"cannot save {path}: {exc}") from None
    return path
