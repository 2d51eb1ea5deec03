"""Evaluation datasets: a folder of face photos with 68-point ground truth.

Layout of ``DATASET_DIR``:

- ``NAME.jpg`` / ``NAME.jpeg`` / ``NAME.png`` + ``NAME.pts`` (300-W format, 68 iBUG points, px);
- optional ``pose.json``: a list of ``{"name", "yaw_deg", "pitch_deg", "roll_deg"}`` (AFLW2000-3D
  angle convention, degrees);
- optional ``dataset.json``: ``{"contour_convention": "300w" | "3d"}``.  ``300w`` (the default):
  the annotated jawline follows the visible outline; ``3d``: it is where the 3D jaw projects,
  even through the cheek on the side turned away (AFLW2000-3D).  A convention given on the
  command line overrides the file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from faceedit.errors import FaceEditError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
CONVENTIONS = ("300w", "3d")
DEFAULT_CONVENTION = "300w"


class DatasetError(FaceEditError):
    """An evaluation dataset folder is missing, empty or inconsistent."""


@dataclass(frozen=True)
class GroundTruthPose:
    """Head pose from ``pose.json``, degrees (AFLW2000-3D convention)."""

    yaw_deg: float
    pitch_deg: float
    roll_deg: float


@dataclass(frozen=True)
class Sample:
    """One image of a dataset: its name (file stem), image and annotation paths, optional pose."""

    name: str
    image_path: Path
    landmarks_path: Path
    pose: GroundTruthPose | None = None


@dataclass(frozen=True)
class Dataset:
    """A dataset folder read by :func:`load_dataset`.

    ``samples`` sorted by name (after ``limit``); ``convention`` "300w" or "3d";
    ``convention_source`` "option", "dataset.json" or "default"; ``n_total`` the number of
    annotated images before ``limit``; ``unpaired_annotations`` names of .pts files without
    an image (ignored).
    """

    root: Path
    samples: tuple[Sample, ...]
    convention: str
    convention_source: str
    n_total: int
    has_poses: bool
    unpaired_annotations: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.root.name


def _names(items, limit: int = 5) -> str:
    items = sorted(items)
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


def _read_json(path: Path):
    """The parsed JSON of ``path``, or DatasetError."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:  # ValueError: not UTF-8 / not JSON / 4300+ digits
        raise DatasetError(f"{path} is not a readable JSON file: {str(exc)[:200]}") from None


def read_poses(path: Path) -> dict[str, GroundTruthPose]:
    """Read ``pose.json`` -> {name: GroundTruthPose}.  Raises DatasetError when malformed."""
    data = _read_json(path)
    if not isinstance(data, list):
        raise DatasetError(f"{path} must hold a list of {{name, yaw_deg, pitch_deg, roll_deg}} entries")
    poses: dict[str, GroundTruthPose] = {}
    for i, entry in enumerate(data):
        try:
            name = str(entry["name"])
            pose = GroundTruthPose(float(entry["yaw_deg"]), float(entry["pitch_deg"]), float(entry["roll_deg"]))
            if not all(math.isfinite(a) for a in (pose.yaw_deg, pose.pitch_deg, pose.roll_deg)):
                raise ValueError("an angle is not finite")
        except (TypeError, KeyError, ValueError, OverflowError) as exc:
            raise DatasetError(
                f"{path}: entry {i} must have name, yaw_deg, pitch_deg and roll_deg (finite numbers); "
                f"got {str(entry)[:200]}"
            ) from exc
        if name in poses:
            raise DatasetError(f"{path}: image {name!r} is listed twice")
        poses[name] = pose
    return poses


def read_convention(path: Path) -> str | None:
    """The ``contour_convention`` of ``dataset.json`` (None when the file does not set one)."""
    data = _read_json(path)
    if not isinstance(data, dict):
        raise DatasetError(f"{path} must hold a JSON object such as {{\"contour_convention\": \"3d\"}}")
    conv = data.get("contour_convention")
    if conv is None:
        return None
    return check_convention(str(conv), f"{path}: contour_convention")


def check_convention(value: str, what: str = "contour convention") -> str:
    """Normalise a convention name ("300w"/"300W"/"3d"/"3D") or raise DatasetError."""
    v = value.strip().lower()
    if v not in CONVENTIONS:
        raise DatasetError(f"{what} must be one of {', '.join(CONVENTIONS)}, got {value!r}")
    return v


def load_dataset(root: str | Path, convention: str | None = None, limit: int | None = None) -> Dataset:
    """Find the annotated images of a dataset folder (nothing is decoded yet).

    ``convention`` overrides ``dataset.json``; ``limit`` keeps the first N images by name.
    Raises :class:`DatasetError` for a missing or empty folder, an image without its .pts,
    two images with the same name, a bad ``pose.json`` / ``dataset.json`` or a bad limit.
    """
    root = Path(root).expanduser()
    if not root.exists():
        raise DatasetError(f"dataset folder {root} does not exist")
    if not root.is_dir():
        raise DatasetError(f"{root} is not a folder; give the folder holding the images and .pts files")
    if limit is not None and int(limit) < 1:
        raise DatasetError(f"--limit must be at least 1, got {limit}")

    images: dict[str, Path] = {}
    annotations: dict[str, Path] = {}
    for p in sorted(root.iterdir()):
        if not p.is_file():
            continue
        suffix = p.suffix.lower()
        if suffix in IMAGE_SUFFIXES:
            if p.stem in images:
                raise DatasetError(f"{root} has two images named {p.stem!r} ({images[p.stem].name}, {p.name})")
            images[p.stem] = p
        elif suffix == ".pts":
            annotations[p.stem] = p
    if not images:
        raise DatasetError(
            f"{root} holds no images ({', '.join(IMAGE_SUFFIXES)}); an evaluation dataset is NAME.jpg + NAME.pts pairs"
        )
    unannotated = set(images) - set(annotations)
    if unannotated:
        raise DatasetError(
            f"{len(unannotated)} image(s) in {root} have no .pts annotation beside them: {_names(unannotated)}"
        )

    poses: dict[str, GroundTruthPose] = {}
    pose_file = root / "pose.json"
    if pose_file.exists():
        poses = read_poses(pose_file)
        unknown = set(poses) - set(images)
        if unknown:
            raise DatasetError(f"{pose_file} lists image(s) the folder does not have: {_names(unknown)}")

    if convention is not None:
        conv, source = check_convention(convention, "--convention"), "option"
    else:
        meta = root / "dataset.json"
        from_file = read_convention(meta) if meta.exists() else None
        conv, source = (from_file, "dataset.json") if from_file else (DEFAULT_CONVENTION, "default")

    names = sorted(images)
    n_total = len(names)
    if limit is not None:
        names = names[: int(limit)]
    samples = tuple(Sample(n, images[n], annotations[n], poses.get(n)) for n in names)
    return Dataset(
        root=root,
        samples=samples,
        convention=conv,
        convention_source=source,
        n_total=n_total,
        has_poses=bool(poses),
        unpaired_annotations=tuple(sorted(set(annotations) - set(images))),
    )
