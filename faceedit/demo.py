"""The demo photo: scikit-image's ``astronaut`` (Eileen Collins, NASA portrait,
public domain), for trying FaceEdit without a photo of one's own
(``faceedit demo``, ``faceedit fit demo``, ``faceedit landmarks demo``: every
command resolves its IMAGE argument through :func:`resolve_image`).

It is written once as a PNG into the user cache, ``$XDG_CACHE_HOME/faceedit``
(default ``~/.cache/faceedit``), atomically, so a path can be handed to anything
that wants a file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from faceedit.errors import ImageError
from faceedit.paths import cache_dir

DEMO_FILENAME = "demo-astronaut.png"
DEMO_CREDIT = "Eileen Collins, NASA astronaut portrait (public domain, NASA), via scikit-image"
#: what every command accepts as IMAGE for the demo photo (a file called demo: ./demo)
DEMO_NAME = "demo"


def resolve_image(name: str | os.PathLike) -> Path:
    """The photo a user named: exactly ``"demo"`` -> :func:`demo_image_path` (a file of that
    name is reached as ``./demo``); anything else -> ``Path(name)`` with ``~`` expanded."""
    if isinstance(name, str) and name == DEMO_NAME:
        return demo_image_path()
    return Path(name).expanduser()


def demo_image_path() -> Path:
    """Path of the demo photo PNG (512 x 512 RGB), written into ``cache_dir()`` on first use."""
    from faceedit.io.images import save_image

    path = cache_dir() / DEMO_FILENAME
    if path.is_file() and path.stat().st_size > 0:
        return path
    rgb = _astronaut()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ImageError(f"cannot create the cache folder {path.parent} for the demo photo: {exc}") from None
    return save_image(path, rgb)


def demo_image() -> np.ndarray:
    """The demo photo as ``(512, 512, 3) uint8`` RGB (read from ``demo_image_path()``)."""
    from faceedit.io.images import load_image

    path = demo_image_path()
    try:
        return load_image(path).rgb
    except ImageError:
        # a damaged cache file (e.g. written by something else): write it again
        path.unlink(missing_ok=True)
        return load_image(demo_image_path()).rgb


def _astronaut() -> np.ndarray:
    from skimage import data

    rgb = np.ascontiguousarray(data.astronaut(), dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ImageError(f"scikit-image's astronaut photo has an unexpected shape {rgb.shape}")
    return rgb
