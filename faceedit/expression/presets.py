"""Expression presets: FACS shape weights as data.

A preset is a set of expression weights over the face model's ARKit-named shapes (see
``resources/facs.json``), each in [0, 1]; shapes it does not name are 0.  The paper's eight
expressions ship as ``resources/expressions/<name>.json`` (``PRESET_NAMES``); a user's own presets
live in ``user_preset_dir()`` (the FaceEdit data folder / "presets"), one JSON file each, written
atomically.  The JSON (docs/FILE_FORMATS.md)::

    {"format": "faceedit-expression-preset", "version": 1, "name": "smiling",
     "description": "...", "weights": {"mouthSmile_L": 0.8, ...}}

Weights are model-independent here (names -> numbers); ``weights_vector`` turns them into the
(K,) vector of one model's ``expression_names`` and refuses names the model lacks.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import ExpressionError

FORMAT = "faceedit-expression-preset"
FORMAT_VERSION = 1
PRESET_NAMES = ("neutral", "angry", "surprised", "smiling", "disgusted", "frowning", "sad", "screaming")
#: a preset name: what a user may type (it becomes the file name, NAME.json)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.+-]{0,63}")
MAX_BYTES = 1 << 20  # a preset file is a few hundred bytes; refuse anything past 1 MiB unread


@dataclass(frozen=True)
class Preset:
    name: str
    weights: dict[str, float] = field(hash=False)  # model shape name -> weight in [0, 1]
    builtin: bool
    description: str = ""
    path: Path | None = None


def builtin_dir() -> Path:
    """Where the shipped presets live: ``resources/expressions``."""
    from faceedit.paths import resources_dir

    return resources_dir() / "expressions"


def user_preset_dir() -> Path:
    """The user's presets: the FaceEdit data folder / "presets" (may not exist yet)."""
    from faceedit.paths import data_dir

    return data_dir() / "presets"


def check_name(name: object) -> str:
    """``name`` if it can be a preset name (letters, digits, space, ``_ . + -``; at most 64), else ExpressionError."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) or name != name.strip():
        raise ExpressionError(
            f"{name!r} cannot be a preset name: use 1-64 letters, digits, spaces or _ . + - "
            "(starting with a letter or digit)"
        )
    return name


def check_weights(weights: object, where: str = "the weights") -> dict[str, float]:
    """A clean copy ``{name: float}`` of ``weights``; ExpressionError when a value is not a number in [0, 1]."""
    if not isinstance(weights, Mapping):
        raise ExpressionError(f"{where}: the weights must be an object of shape name -> number, not {type(weights).__name__}")
    out: dict[str, float] = {}
    for name, w in weights.items():
        if not isinstance(name, str) or not name:
            raise ExpressionError(f"{where}: shape names must be non-empty strings, not {name!r}")
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(float(w)):
            raise ExpressionError(f"{where}: the weight of {name} must be a number, not {w!r}")
        if not 0.0 <= float(w) <= 1.0:
            raise ExpressionError(f"{where}: the weight of {name} is {w}; expression weights lie in [0, 1]")
        out[name] = float(w)
    return out


def parse_preset(data: object, where: str, builtin: bool = False, path: Path | None = None) -> Preset:
    """A Preset from decoded preset JSON (ExpressionError naming ``where`` when it is not one)."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ExpressionError(f"{where} is not a FaceEdit expression preset (no \"format\": \"{FORMAT}\")")
    if data.get("version") != FORMAT_VERSION:
        raise ExpressionError(
            f"{where} is a preset of format version {data.get('version')!r}; this FaceEdit reads version {FORMAT_VERSION}"
        )
    name = data.get("name")
    try:
        check_name(name)
    except ExpressionError as exc:
        raise ExpressionError(f"{where}: {exc}") from None
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ExpressionError(f"{where}: \"description\" must be text")
    if "weights" not in data:
        raise ExpressionError(f"{where} has no \"weights\"")
    return Preset(name, check_weights(data["weights"], where), builtin, description, path)


def read_preset_file(path: str | Path, builtin: bool = False) -> Preset:
    """Read one preset file (ExpressionError naming the file when it is missing, damaged or not a preset)."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_BYTES:
            raise ExpressionError(f"the preset {path} is {path.stat().st_size} bytes: not a preset file")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ExpressionError(f"the preset file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ExpressionError(f"cannot read the preset {path}: {exc}") from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ExpressionError(f"the preset {path} is damaged (not valid JSON: {exc})") from None
    return parse_preset(data, f"the preset {path}", builtin, path)


def _builtin_presets() -> list[Preset]:
    folder = builtin_dir()
    out = []
    for name in PRESET_NAMES:
        p = read_preset_file(folder / f"{name}.json", builtin=True)
        if p.name != name:
            raise ExpressionError(f"the shipped preset {p.path} is named {p.name!r}, not {name!r} (a broken installation?)")
        out.append(p)
    return out


def _is_builtin_name(name: str) -> bool:
    return name.casefold() in {n.casefold() for n in PRESET_NAMES}


def _user_presets(user_dir: Path | None) -> tuple[list[Preset], list[str]]:
    """The readable user presets (sorted by name) and a warning for each file that is not one."""
    folder = Path(user_dir) if user_dir is not None else user_preset_dir()
    presets, problems = [], []
    try:
        files = sorted(p for p in folder.glob("*.json") if not p.name.startswith("."))
    except OSError:
        return [], []
    for f in files:
        try:
            p = read_preset_file(f)
        except ExpressionError as exc:
            problems.append(str(exc))
            continue
        if _is_builtin_name(p.name):
            problems.append(f"the user preset {f} is named {p.name!r} like a built-in preset: skipped")
            continue
        presets.append(p)
    presets.sort(key=lambda p: p.name.casefold())
    return presets, problems


def list_presets(user_dir: Path | None = None) -> list[Preset]:
    """The built-in presets (in ``PRESET_NAMES`` order) then the user's (by name); damaged user files are skipped
    (``user_preset_problems`` says which)."""
    return _builtin_presets() + _user_presets(user_dir)[0]


def user_preset_problems(user_dir: Path | None = None) -> list[str]:
    """One message per file in the user's preset folder that ``list_presets`` skipped."""
    return _user_presets(user_dir)[1]


def _user_path(name: str, user_dir: Path | None) -> Path:
    folder = Path(user_dir) if user_dir is not None else user_preset_dir()
    return folder / f"{name}.json"


def load_preset(name: str, user_dir: Path | None = None) -> Preset:
    """The preset called ``name`` (built-in first; names compare case-insensitively) -> Preset.
    ExpressionError when there is none or its file is damaged."""
    if not isinstance(name, str):
        raise ExpressionError(f"a preset name must be text, not {name!r}")
    if _is_builtin_name(name):
        key = name.casefold()
        return next(p for p in _builtin_presets() if p.name.casefold() == key)
    check_name(name)
    path = _user_path(name, user_dir)
    if path.is_file():
        return read_preset_file(path)
    users = _user_presets(user_dir)[0]
    for p in users:
        if p.name.casefold() == name.casefold():
            return p
    known = list(PRESET_NAMES) + [p.name for p in users]
    raise ExpressionError(f"there is no expression preset {name!r}; the presets are: {', '.join(known)}")


def save_user_preset(name: str, weights: Mapping[str, float], user_dir: Path | None = None, description: str = "") -> Path:
    """Write ``weights`` as the user preset ``name`` (atomic; replaces a user preset of that name) -> its path.
    Refuses the built-in names and weights outside [0, 1] (ExpressionError)."""
    from faceedit.io.atomic import atomic_write

    check_name(name)
    if _is_builtin_name(name):
        raise ExpressionError(f"{name!r} is a built-in preset: save yours under another name")
    clean = check_weights(weights, f"the preset {name!r}")
    if not isinstance(description, str):
        raise ExpressionError("a preset description must be text")
    path = _user_path(name, user_dir)
    data = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "name": name,
        "description": description,
        "weights": {k: round(v, 6) for k, v in clean.items() if v != 0.0},
    }
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
    except OSError as exc:
        raise ExpressionError(f"cannot save the preset {name!r} to {path}: {exc.strerror or exc}") from None
    return path


def delete_user_preset(name: str, user_dir: Path | None = None) -> None:
    """Delete the user preset ``name``; ExpressionError for a built-in name or a preset that does not exist."""
    if isinstance(name, str) and _is_builtin_name(name):
        raise ExpressionError(f"{name!r} is a built-in preset and cannot be deleted")
    preset = load_preset(name, user_dir)
    try:
        Path(preset.path).unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise ExpressionError(f"cannot delete the preset {name!r} ({preset.path}): {exc.strerror or exc}") from None


def scale(weights: Mapping[str, float], intensity: float) -> dict[str, float]:
    """Every weight times ``intensity`` (>= 0), clipped to [0, 1]."""
    if isinstance(intensity, bool) or not isinstance(intensity, (int, float)) or not math.isfinite(intensity) or intensity < 0:
        raise ExpressionError(f"the intensity must be a number >= 0, not {intensity!r}")
    return {k: float(min(1.0, max(0.0, float(v) * intensity))) for k, v in weights.items()}


def mix(a: Mapping[str, float], b: Mapping[str, float], t: float) -> dict[str, float]:
    """(1 - t) a + t b over the union of names (a missing name is 0); ``t`` in [0, 1]."""
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or not 0.0 <= t <= 1.0:
        raise ExpressionError(f"the mixing amount must be a number in [0, 1], not {t!r}")
    names = list(a) + [k for k in b if k not in a]
    return {k: float(min(1.0, max(0.0, (1.0 - t) * float(a.get(k, 0.0)) + t * float(b.get(k, 0.0))))) for k in names}


def weights_vector(weights: Mapping[str, float], names: Sequence[str]) -> np.ndarray:
    """The (K,) float64 vector over a model's ``names`` (absent names 0); ExpressionError for a name the model lacks."""
    index = {n: i for i, n in enumerate(names)}
    unknown = [k for k in weights if k not in index]
    if unknown:
        raise ExpressionError(
            f"the face model has no expression shape {', '.join(map(repr, unknown))} "
            f"(it has {len(names)}, e.g. {', '.join(list(names)[:4])})"
        )
    out = np.zeros(len(names), np.float64)
    for k, v in check_weights(weights).items():
        out[index[k]] = v
    return out


def weights_dict(vector: Sequence[float] | np.ndarray, names: Sequence[str]) -> dict[str, float]:
    """``{name: w}`` of a (K,) weight vector (all K names)."""
    v = np.asarray(vector, np.float64).reshape(-1)
    if v.shape[0] != len(names):
        raise ExpressionError(f"{v.shape[0]} expression weights for a model with {len(names)} expression shapes")
    return {n: float(x) for n, x in zip(names, v)}


def read_weights_file(path: str | Path) -> dict[str, float]:
    """Expression weights from a JSON file: a preset file, or a plain object ``{shape name: weight}``
    (ExpressionError naming the file when it is neither)."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_BYTES:
            raise ExpressionError(f"the weights file {path} is {path.stat().st_size} bytes: not a weights file")
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExpressionError(f"the weights file {path} does not exist") from None
    except IsADirectoryError:
        raise ExpressionError(f"the weights file {path} is a folder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ExpressionError(f"cannot read the weights file {path}: {exc}") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ExpressionError(f"the weights file {path} is not valid JSON ({exc})") from None
    if isinstance(data, dict) and "format" in data:
        return parse_preset(data, f"the weights file {path}").weights
    return check_weights(data, f"the weights file {path}")
