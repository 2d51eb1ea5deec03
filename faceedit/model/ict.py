"""Reader for the ICT Face Model Light (ICT-FaceKit, MIT licence).

A source is a directory, a ``.zip`` (as downloaded from the upstream repository
ICT-VGL/ICT-FaceKit) or a ``.tar.*`` archive; somewhere inside it there is a
``FaceXModel/`` folder with ``generic_neutral_mesh.obj``, ``identity000..099.obj``,
one OBJ per expression and ``vertex_indices.json``.  Identity and expression OBJs
are full meshes; we store them as displacements from the neutral mesh.
"""

from __future__ import annotations

import json
import re
import tarfile
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from faceedit.errors import ModelError
from faceedit.model.face_model import FaceModel
from faceedit.model.symmetry import symmetry_map

NEUTRAL = "generic_neutral_mesh.obj"
INDEX_FILE = "vertex_indices.json"
IDENTITY_RE = re.compile(r"identity(\d{3})\.obj$")

# Vertex index ranges [start, stop) of the geometry groups, from the ICT README tables.
VERTEX_RANGES: dict[str, tuple[int, int]] = {
    "face": (0, 9409),
    "narrow_face": (0, 6706),
    "head_neck": (9409, 11248),
    "mouth_socket": (11248, 13294),
    "eye_socket_left": (13294, 13678),
    "eye_socket_right": (13678, 14062),
    "gums_tongue": (14062, 17039),
    "teeth": (17039, 21451),
    "eyeball_left": (21451, 23021),
    "eyeball_right": (23021, 24591),
    "lacrimal_fluid": (24591, 24999),
    "eye_blend": (24999, 25047),
    "eye_occlusion": (25047, 25351),
    "eyelashes": (25351, 26719),
}
# Composite masks used by rendering and texturing.
COMPOSITE_MASKS: dict[str, tuple[str, ...]] = {
    "eyes": ("eyeball_left", "eyeball_right", "lacrimal_fluid", "eye_blend", "eye_occlusion", "eyelashes"),
    "mouth_interior": ("mouth_socket", "gums_tongue", "teeth"),
    "skin": ("face", "head_neck"),
}
# Jawline candidate lists from the ICT README ("Right jawline (substitutes 0-7 in Multi PIE)" etc.).
JAWLINE_RIGHT = (1278, 1272, 12, 1834, 243, 781, 2199, 1447)
JAWLINE_LEFT = (3661, 4390, 3022, 2484, 4036, 2253, 3490, 3496)
JAWLINE_RIGHT_EXTENDED = (1280, 1278, 1275, 1272, 1248, 12, 820, 1834, 1902, 243, 844, 781, 1673, 2199, 801, 1447, 800)
JAWLINE_LEFT_EXTENDED = (3041, 3661, 3042, 4390, 3880, 3022, 3085, 2484, 4102, 4036, 3061, 2253, 3466, 3490, 3493, 3496, 3498)
N_IDENTITY = 100

Progress = Callable[[int, int, str], None]


# -- reading files out of a directory / zip / tar -----------------------------------
class _Source:
    """Uniform access to the FaceXModel files of a directory, zip or tar source."""

    def __init__(self, path: Path):
        self.path = path
        self._files: dict[str, Callable[[], bytes]] = {}
        if not path.exists():
            raise ModelError(f"face model source not found: {path}")
        try:
            if path.is_dir():
                for p in path.rglob("*"):
                    if p.is_file():
                        self._files[p.relative_to(path).as_posix()] = p.read_bytes
            elif zipfile.is_zipfile(path):
                zf = zipfile.ZipFile(path)
                for info in zf.infolist():
                    if not info.is_dir():
                        self._files[info.filename] = (lambda i=info: zf.read(i))
            elif tarfile.is_tarfile(path):
                self._read_tar(path)
            else:
                raise ModelError(f"{path} is neither a folder, a .zip nor a .tar archive of the ICT Face Model")
        except (OSError, zipfile.BadZipFile, tarfile.TarError, EOFError) as exc:
            raise ModelError(f"cannot read face model source {path}: {exc}") from exc
        self.folder = self._find_folder()

    def _read_tar(self, path: Path) -> None:
        # Compressed tars (.tar.xz) are slow to seek: read members in one sequential pass.
        contents: dict[str, bytes] = {}
        with tarfile.open(path, "r:*") as tf:
            for member in tf:
                if member.isfile() and (member.name.endswith(".obj") or member.name.endswith(".json")):
                    f = tf.extractfile(member)
                    if f is not None:
                        contents[member.name] = f.read()
        for name, data in contents.items():
            self._files[name] = (lambda d=data: d)

    def _find_folder(self) -> str:
        hits = [n for n in self._files if n.endswith("/" + NEUTRAL) or n == NEUTRAL]
        if not hits:
            raise ModelError(
                f"{self.path} does not contain the ICT Face Model: no {NEUTRAL} found "
                "(expected a FaceXModel/ folder from ICT-VGL/ICT-FaceKit)"
            )
        hits.sort(key=len)
        return hits[0][: -len(NEUTRAL)]

    def names(self) -> Iterator[str]:
        for n in self._files:
            if n.startswith(self.folder) and "/" not in n[len(self.folder):]:
                yield n[len(self.folder):]

    def read(self, name: str) -> bytes:
        key = self.folder + name
        if key not in self._files:
            raise ModelError(f"the face model source {self.path} lacks {name}")
        return self._files[key]()


# -- OBJ parsing --------------------------------------------------------------------
def parse_obj_vertices(data: bytes, name: str = "OBJ") -> np.ndarray:
    """Vertex positions of an OBJ file's bytes -> (N,3) float64."""
    lines = [line[2:] for line in data.split(b"\n") if line.startswith(b"v ")]
    try:
        values = np.array(b" ".join(lines).split(), dtype=np.float64)
        return values.reshape(len(lines), 3)
    except ValueError as exc:
        raise ModelError(f"{name}: malformed vertex lines ({exc})") from exc


def parse_obj_topology(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Faces of an OBJ (triangles and quads, ``v/vt`` form) split into triangles.

    Returns (triangles (F,3) int32 vertex ids, triangle_uvs (F,3) int32 uv ids,
    uv_coords (T,2) float32, triangle_groups (F,) int16 material ids, material names).
    """
    uvs: list[bytes] = []
    tri_v: list[tuple[int, int, int]] = []
    tri_t: list[tuple[int, int, int]] = []
    groups: list[int] = []
    materials: list[str] = []
    current = -1
    for line in data.split(b"\n"):
        if line.startswith(b"vt "):
            uvs.append(line[3:])
        elif line.startswith(b"f "):
            corners = [c.split(b"/") for c in line[2:].split()]
            v = [int(c[0]) - 1 for c in corners]
            t = [int(c[1]) - 1 if len(c) > 1 and c[1] else -1 for c in corners]
            for k in range(1, len(v) - 1):  # fan triangulation (quads -> 2 triangles)
                tri_v.append((v[0], v[k], v[k + 1]))
                tri_t.append((t[0], t[k], t[k + 1]))
                groups.append(current)
        elif line.startswith(b"usemtl "):
            materials.append(line[7:].strip().decode())
            current = len(materials) - 1
    uv = np.array(b" ".join(uvs).split(), dtype=np.float32).reshape(len(uvs), -1)[:, :2]
    return (
        np.asarray(tri_v, np.int32),
        np.asarray(tri_t, np.int32),
        uv,
        np.asarray(groups, np.int16),
        materials,
    )


# -- the reader ---------------------------------------------------------------------
def read_ict(source: str | Path, progress: Progress | None = None) -> FaceModel:
    """Read and validate the ICT Face Model Light from a directory, .zip or .tar.* -> FaceModel.

    ``progress(done, total, what)`` is called once per file read.
    Raises ModelError naming the file when anything is missing or inconsistent.
    """
    src = _Source(Path(source))
    try:
        index = json.loads(src.read(INDEX_FILE).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{INDEX_FILE} in {src.path} is not valid JSON: {exc}") from exc
    expression_names = tuple(index.get("expressions") or ())
    if not expression_names:
        raise ModelError(f"{INDEX_FILE} in {src.path} lists no expressions")
    landmarks = np.asarray(index.get("idx_to_landmark_verts") or (), np.int64)
    if landmarks.shape != (68,):
        raise ModelError(f"{INDEX_FILE} must list 68 landmark vertices, it lists {landmarks.size}")

    names = set(src.names())
    identity_files = sorted(n for n in names if IDENTITY_RE.match(n))
    if len(identity_files) != N_IDENTITY:
        raise ModelError(f"expected {N_IDENTITY} identity OBJs (identity000-099.obj), found {len(identity_files)}")
    missing = [e for e in expression_names if e + ".obj" not in names]
    if missing:
        raise ModelError(f"expressions named in {INDEX_FILE} have no OBJ: {', '.join(missing)}")

    total = 1 + len(identity_files) + len(expression_names)
    done = 0

    def tick(what: str) -> None:
        nonlocal done
        done += 1
        if progress:
            progress(done, total, what)

    neutral_bytes = src.read(NEUTRAL)
    neutral = parse_obj_vertices(neutral_bytes, NEUTRAL)
    triangles, triangle_uvs, uv_coords, _groups, _materials = parse_obj_topology(neutral_bytes)
    tick(NEUTRAL)
    n = neutral.shape[0]
    if n != VERTEX_RANGES["eyelashes"][1]:
        raise ModelError(f"{NEUTRAL} has {n} vertices, the ICT Face Model Light has {VERTEX_RANGES['eyelashes'][1]}")
    if triangles.size == 0 or triangles.min() < 0 or triangles.max() >= n:
        raise ModelError(f"{NEUTRAL}: face indices out of range")
    if triangle_uvs.min() < 0 or triangle_uvs.max() >= len(uv_coords):
        raise ModelError(f"{NEUTRAL}: texture coordinate indices out of range")
    if landmarks.min() < 0 or landmarks.max() >= n:
        raise ModelError(f"{INDEX_FILE}: landmark vertex index out of range")

    def displacement(fname: str) -> np.ndarray:
        v = parse_obj_vertices(src.read(fname), fname)
        if v.shape != neutral.shape:
            raise ModelError(f"{fname} has {v.shape[0]} vertices, {NEUTRAL} has {n}: the files do not belong together")
        tick(fname)
        return (v - neutral).astype(np.float32)

    identity = np.stack([displacement(f) for f in identity_files])
    expression = np.stack([displacement(e + ".obj") for e in expression_names])
    if not (np.isfinite(identity).all() and np.isfinite(expression).all()):
        raise ModelError("the face model has non-finite vertex coordinates")

    masks = {}
    for name, (a, b) in VERTEX_RANGES.items():
        m = np.zeros(n, bool)
        m[a:b] = True
        masks[name] = m
    for name, parts in COMPOSITE_MASKS.items():
        masks[name] = np.logical_or.reduce([masks[p] for p in parts])

    return FaceModel(
        neutral=neutral.astype(np.float32),
        identity_basis=identity,
        expression_basis=expression,
        expression_names=expression_names,
        triangles=triangles,
        uv_coords=uv_coords,
        triangle_uvs=triangle_uvs,
        landmark_vertices=landmarks,
        jawline_right=np.asarray(JAWLINE_RIGHT, np.int64),
        jawline_left=np.asarray(JAWLINE_LEFT, np.int64),
        jawline_right_extended=np.asarray(JAWLINE_RIGHT_EXTENDED, np.int64),
        jawline_left_extended=np.asarray(JAWLINE_LEFT_EXTENDED, np.int64),
        vertex_masks=masks,
        symmetry=symmetry_map(neutral),
        source=str(source),
    )
