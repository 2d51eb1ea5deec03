"""Where FaceEdit keeps its files (XDG base directories)."""

from __future__ import annotations

import os
from pathlib import Path

MODEL_ENV = "FACEEDIT_MODEL"


def data_dir() -> Path:
    """The user's FaceEdit data folder: ``$XDG_DATA_HOME/faceedit`` (default ``~/.local/share/faceedit``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "faceedit"


def config_dir() -> Path:
    """The user's FaceEdit config folder: ``$XDG_CONFIG_HOME/faceedit``."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "faceedit"


def cache_dir() -> Path:
    """The user's FaceEdit cache folder: ``$XDG_CACHE_HOME/faceedit`` (default ``~/.cache/faceedit``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "faceedit"


def compiled_model_path() -> Path:
    """Path of the compiled face model: ``$FACEEDIT_MODEL`` if set, else ``data_dir()/ict-facekit.npz``."""
    env = os.environ.get(MODEL_ENV)
    if env:
        return Path(env).expanduser()
    return data_dir() / "ict-facekit.npz"


def resources_dir() -> Path:
    """The ``resources/`` folder shipped with the package (FACS table, presets, demo data)."""
    from importlib.resources import files

    return Path(str(files("faceedit.resources")))
