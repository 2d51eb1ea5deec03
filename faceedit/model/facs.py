"""The FACS table of the ICT expression shapes, as data (``resources/facs.json``).

- ``action_units``: ICT's README table "closest relation to FACS units" (AU code,
  AU name, the shapes that make it), in the README's order, each with ``effect``: what
  the unit does in plain words (ours, for the editor's tooltips; optional);
- ``regions``: every expression shape exactly once, grouped by face region
  (brows, eyes, cheeks, nose, mouth, jaw) in slider order, each with a display
  label and the code of the AU row listing it (None where ICT names none).

``load_facs()`` -> FacsTable; ``FacsTable.check(expression_names)`` lists where a
model's expression names and the table disagree.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from faceedit.errors import ModelError

FORMAT = "faceedit-facs"
FORMAT_VERSION = 1
FACS_FILE = "facs.json"


@dataclass(frozen=True)
class ActionUnit:
    """One row of ICT's FACS table: ``code`` e.g. "AU12", ``name`` e.g. "Lip corner puller"."""

    code: str
    name: str
    shapes: tuple[str, ...]
    effect: str = ""  # what it does, e.g. "smile"

    @property
    def label(self) -> str:
        """e.g. "AU12 Lip corner puller"."""
        return f"{self.code} {self.name}"

    @property
    def description(self) -> str:
        """e.g. "AU12 lip corner puller: smile" (without an effect: the label)."""
        return f"{self.code} {self.name.lower()}: {self.effect}" if self.effect else self.label


@dataclass(frozen=True)
class FacsShape:
    """An expression shape as the editor shows it."""

    name: str  # model expression name, e.g. "mouthSmile_L"
    label: str  # display label, e.g. "Smile (left)"
    region: str  # region name, e.g. "mouth"
    au: ActionUnit | None  # the ICT table row listing this shape, if any

    @property
    def side(self) -> str | None:
        """"left" / "right" (the subject's) for ``_L`` / ``_R`` shapes, else None."""
        return {"_L": "left", "_R": "right"}.get(self.name[-2:])

    @property
    def au_label(self) -> str | None:
        """e.g. "AU12 Lip corner puller", None when the shape has no AU."""
        return self.au.label if self.au else None


@dataclass(frozen=True)
class FacsRegion:
    """A group of sliders: ``name`` e.g. "mouth", ``label`` e.g. "Mouth"."""

    name: str
    label: str
    shapes: tuple[FacsShape, ...]


@dataclass(frozen=True)
class FacsTable:
    action_units: tuple[ActionUnit, ...]
    regions: tuple[FacsRegion, ...]

    @property
    def shapes(self) -> tuple[FacsShape, ...]:
        """All shapes, region by region in slider order."""
        return tuple(s for r in self.regions for s in r.shapes)

    @property
    def shape_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.shapes)

    def shape(self, name: str) -> FacsShape:
        """The entry of an expression shape (KeyError names the known ones)."""
        for s in self.shapes:
            if s.name == name:
                return s
        raise KeyError(f"no expression shape {name!r} in the FACS table; it has: {', '.join(self.shape_names)}")

    def region(self, name: str) -> FacsRegion:
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(f"no region {name!r}; the regions are: {', '.join(r.name for r in self.regions)}")

    def check(self, expression_names: tuple[str, ...] | list[str]) -> list[str]:
        """Disagreements between the table and a model's expression names (empty list: they match)."""
        names, ours = list(expression_names), set(self.shape_names)
        problems = []
        missing = [n for n in names if n not in ours]
        if missing:
            problems.append(f"model expressions not in the FACS table: {', '.join(missing)}")
        extra = sorted(ours - set(names))
        if extra:
            problems.append(f"FACS table shapes the model lacks: {', '.join(extra)}")
        return problems

    def require_match(self, expression_names: tuple[str, ...] | list[str]) -> None:
        """Raise ModelError when ``check`` finds problems."""
        problems = self.check(expression_names)
        if problems:
            raise ModelError("the face model does not match the FACS table: " + "; ".join(problems))


def parse_facs(data: object, where: str = FACS_FILE) -> FacsTable:
    """Build and validate a FacsTable from the decoded JSON of ``facs.json``."""

    def bad(why: str) -> ModelError:
        return ModelError(f"the FACS table {where} is invalid: {why}")

    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise bad(f"not a {FORMAT} file")
    if data.get("version") != FORMAT_VERSION:
        raise bad(f"format version {data.get('version')}, this FaceEdit reads {FORMAT_VERSION}")
    try:
        aus = tuple(
            ActionUnit(str(a["code"]), str(a["name"]), tuple(str(s) for s in a["shapes"]), str(a.get("effect") or ""))
            for a in data["action_units"]
        )
        raw_regions = [(str(r["name"]), str(r["label"]), list(r["shapes"])) for r in data["regions"]]
        regions = []
        for rname, rlabel, shapes in raw_regions:
            entries = []
            for s in shapes:
                name, label, code = str(s["name"]), str(s["label"]), s.get("au")
                au = None
                if code is not None:
                    rows = [a for a in aus if a.code == code and name in a.shapes]
                    if len(rows) != 1:
                        raise bad(f"shape {name} names {code}, but {len(rows)} rows of that code list it")
                    au = rows[0]
                entries.append(FacsShape(name, label, rname, au))
            regions.append(FacsRegion(rname, rlabel, tuple(entries)))
    except (KeyError, TypeError, AttributeError) as exc:
        raise bad(f"missing or malformed field ({exc!r})") from exc
    table = FacsTable(aus, tuple(regions))
    names = table.shape_names
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise bad(f"shapes in more than one place: {', '.join(dupes)}")
    for a in aus:
        for s in a.shapes:
            if s not in names:
                raise bad(f"{a.label} lists {s}, which no region has")
            if table.shape(s).au is None:
                raise bad(f"{a.label} lists {s}, whose entry names no AU")
    return table


@lru_cache(maxsize=4)
def _load(path: Path) -> FacsTable:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ModelError(f"the FACS table {path} is missing (a broken installation of FaceEdit?)") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"cannot read the FACS table {path}: {exc}") from exc
    return parse_facs(data, str(path))


def facs_path() -> Path:
    """Where the shipped table lives: ``resources_dir()/facs.json``."""
    from faceedit.paths import resources_dir

    return resources_dir() / FACS_FILE


def load_facs(path: str | Path | None = None) -> FacsTable:
    """Load the FACS table (default: the one shipped in ``resources/``) -> FacsTable (cached)."""
    return _load(Path(path) if path is not None else facs_path())
