"""Reader for the ICT Face Model Light (ICT-FaceKit, MIT licence).

A source is a directory, a ``.zip`` (as downloaded from the upstream repository
ICT-VGL/ICT-FaceKit) or a ``.tar.*`` archive; somewhere inside it there is a
``FaceXModel/`` folder with ``generic_neutral_mesh.obj``, ``identity000..099.obj``,
one OBJ per expression and ``vertex_indices.json``.  Identity and expression OBJs
are full meshes; we store them as displacements from the neutral mesh.

Speed: the files are read (and, for archives, decompressed) by a background
thread while the main thread parses the vertex lines, so on two cores reading a
``.tar.xz`` costs little more than decompressing it.  Tar archives are read in one
sequential pass (seeking in a compressed stream means decompressing again).
"""

from __future__ import annotations

import hashlib
import io
import json
import queue
import re
import tarfile
import threading
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from faceedit.errors import ModelError
from faceedit.model.face_model import FaceModel
from faceedit.model.symmetry import symmetry_map

try:
    from lzma import LZMAError
except ImportError:  # Python built without lzma: .tar.xz cannot be opened anyway
    LZMAError = OSError  # type: ignore[misc,assignment]

# what reading a damaged folder / zip / tar can raise
_READ_ERRORS = (OSError, EOFError, zipfile.BadZipFile, tarfile.TarError, zlib.error, LZMAError)

NEUTRAL = "generic_neutral_mesh.obj"
INDEX_FILE = "vertex_indices.json"
IDENTITY_RE = re.compile(r"identity(\d{3})\.obj$")
N_IDENTITY = 100
N_VERTICES = 26719  # README: "All [0:26718] ... 26719"

# Geometry groups [start, stop) from the README's topology tables, left and right
# separately.  "left" is the subject's left (x > 0 in model space).
GEOMETRY_GROUPS: tuple[tuple[str, int, int], ...] = (
    ("face", 0, 9409),
    ("head_neck", 9409, 11248),
    ("mouth_socket", 11248, 13294),
    ("eye_socket_left", 13294, 13678),
    ("eye_socket_right", 13678, 14062),
    ("gums_tongue", 14062, 17039),
    ("teeth", 17039, 21451),
    ("eyeball_left", 21451, 23021),
    ("eyeball_right", 23021, 24591),
    ("lacrimal_fluid_left", 24591, 24795),
    ("lacrimal_fluid_right", 24795, 24999),
    ("eye_blend_left", 24999, 25023),
    ("eye_blend_right", 25023, 25047),
    ("eye_occlusion_left", 25047, 25199),
    ("eye_occlusion_right", 25199, 25351),
    ("eyelashes_left", 25351, 26035),
    ("eyelashes_right", 26035, 26719),
)
# Vertex index ranges [start, stop) of the named vertex masks (README tables).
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
    # finer parts (README "Eyeball Details" and the left/right rows)
    "sclera_left": (21451, 22221),
    "iris_left": (22221, 23021),
    "sclera_right": (23021, 23791),
    "iris_right": (23791, 24591),
    "lacrimal_fluid_left": (24591, 24795),
    "lacrimal_fluid_right": (24795, 24999),
    "eye_blend_left": (24999, 25023),
    "eye_blend_right": (25023, 25047),
    "eye_occlusion_left": (25047, 25199),
    "eye_occlusion_right": (25199, 25351),
    "eyelashes_left": (25351, 26035),
    "eyelashes_right": (26035, 26719),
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

Progress = Callable[[int, int, str], None]
"""``progress(done, total, what)``: ``done``/``total`` in bytes of the source read so far
(compressed bytes for a tar archive), ``what`` the file just processed."""


def mirror_groups() -> list[tuple[int, int, int, int]]:
    """``(start, stop, mirror_start, mirror_stop)`` of every ICT geometry group, for ``symmetry_map``."""
    ranges = {name: (a, b) for name, a, b in GEOMETRY_GROUPS}
    out = []
    for name, a, b in GEOMETRY_GROUPS:
        if name.endswith("_left"):
            other = name[: -len("_left")] + "_right"
        elif name.endswith("_right"):
            other = name[: -len("_right")] + "_left"
        else:
            other = name
        out.append((a, b, *ranges[other]))
    return out


def ict_symmetry(neutral: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Mirror partner of every ICT vertex -> (N,) int64 (searched within the mirrored geometry group)."""
    return symmetry_map(neutral, triangles, mirror_groups())


# -- OBJ parsing --------------------------------------------------------------------
_VERTEX_BLOCK_END = re.compile(rb"\n(?!v )")


@dataclass(frozen=True)
class _ObjParts:
    """An OBJ split into its vertex lines and the rest (texture coordinates, faces, materials)."""

    vertex_lines: bytes  # "v x y z" lines
    rest_digest: bytes  # sha256 of the non-vertex, non-comment part: equal digests = equal topology


def _split_obj(data: bytes) -> _ObjParts:
    """Separate vertex lines from the rest.  Fast path: one contiguous block of ``v`` lines
    (every ICT file, and most exported OBJs); otherwise the lines are filtered one by one."""
    start = 0 if data.startswith(b"v ") else data.find(b"\nv ") + 1
    if start == 0 and not data.startswith(b"v "):
        return _ObjParts(b"", hashlib.sha256(data).digest())
    m = _VERTEX_BLOCK_END.search(data, start)
    end = m.start() + 1 if m else len(data)
    if data.find(b"\nv ", end - 1) < 0:
        return _ObjParts(data[start:end], hashlib.sha256(memoryview(data)[end:]).digest())
    lines = data.split(b"\n")
    vertex = b"\n".join(line for line in lines if line.startswith(b"v "))
    rest = b"\n".join(line for line in lines if not line.startswith((b"v ", b"#")))
    return _ObjParts(vertex, hashlib.sha256(rest).digest())


def _parse_vertex_lines(lines: bytes, name: str) -> np.ndarray:
    if not lines:
        return np.zeros((0, 3))
    try:
        return np.loadtxt(io.BytesIO(lines), usecols=(1, 2, 3), ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise ModelError(f"{name}: malformed vertex lines ({exc})") from exc


def parse_obj_vertices(data: bytes, name: str = "OBJ") -> np.ndarray:
    """Vertex positions of an OBJ file's bytes -> (N,3) float64 (the OBJ's units, cm for ICT)."""
    return _parse_vertex_lines(_split_obj(data).vertex_lines, name)


def parse_obj_topology(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Faces of an OBJ (polygons in ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` form) split into triangles.

    Returns (triangles (F,3) int32 vertex ids, triangle_uvs (F,3) int32 uv ids, -1
    where a corner has none, uv_coords (T,2) float32, triangle_groups (F,) int16
    material ids (-1 before the first ``usemtl``), material names).  Polygons are
    fan-triangulated in file order (a quad gives 2 triangles).  Only positive
    (absolute) indices are supported.  Raises ValueError on malformed lines.
    """
    uvs: list[bytes] = []
    faces: list[bytes] = []
    material_starts: list[int] = []  # polygon index where each usemtl begins
    materials: list[str] = []
    for line in data.split(b"\n"):
        if line.startswith(b"f "):
            faces.append(line[2:])
        elif line.startswith(b"vt "):
            uvs.append(line[3:])
        elif line.startswith(b"usemtl "):
            material_starts.append(len(faces))
            materials.append(line[7:].strip().decode(errors="replace"))
    if not faces:  # no polygons (e.g. a point cloud): no triangles
        empty = np.zeros((0, 3), np.int32)
        return empty, empty.copy(), np.zeros((0, 2), np.float32), np.zeros(0, np.int16), materials
    uv = np.array(b" ".join(uvs).split(), dtype=np.float32)
    uv = uv.reshape(len(uvs), -1)[:, :2] if uvs else np.zeros((0, 2), np.float32)
    corners = np.array([len(f.split()) for f in faces], np.int64)
    if corners.size and corners.min() < 3:
        raise ValueError("a face with fewer than 3 corners")
    joined = b" ".join(faces)
    tokens = joined.split()
    slashes = joined.count(b"/")
    if slashes == 0:  # "v" corners
        pairs = np.stack([np.array(tokens, dtype=np.int64) - 1, np.full(len(tokens), -1, np.int64)], axis=1)
    elif slashes == len(tokens) and b"//" not in joined:  # all "v/vt": ICT's form
        pairs = np.array(joined.replace(b"/", b" ").split(), dtype=np.int64).reshape(-1, 2) - 1
    else:
        pairs = np.array(
            [[int(p[0]) - 1, int(p[1]) - 1 if len(p) > 1 and p[1] else -1] for p in (t.split(b"/") for t in tokens)],
            np.int64,
        ).reshape(-1, 2)
    # fan triangulation: polygon i with k corners starting at corner c gives
    # triangles (c, c+j, c+j+1) for j = 1 .. k-2, in file order
    first = np.concatenate([[0], np.cumsum(corners)[:-1]]).astype(np.int64)
    n_tri = corners - 2
    poly = np.repeat(np.arange(len(faces)), n_tri)
    j = np.arange(int(n_tri.sum())) - np.repeat(np.concatenate([[0], np.cumsum(n_tri)[:-1]]), n_tri) + 1
    c0 = first[poly]
    ids = np.stack([c0, c0 + j, c0 + j + 1], axis=1)
    tri_v = pairs[ids, 0]
    tri_t = pairs[ids, 1]
    tri_t[tri_t < -1] = -1
    groups = np.full(len(faces), -1, np.int16)
    for k, s in enumerate(material_starts):
        groups[s:] = k
    return tri_v.astype(np.int32), tri_t.astype(np.int32), uv, groups[poly], materials


# -- reading files out of a directory / zip / tar -----------------------------------
# An item produced by a reader thread: (name inside the source, bytes, OBJ parts or
# None, bytes of the source consumed so far).
_Item = tuple[str, bytes, "_ObjParts | None", int]
_END = object()


def _prepare(name: str, data: bytes) -> _ObjParts | None:
    return _split_obj(data) if name.endswith(".obj") else None


def _background(produce: Callable[[Callable[[_Item], bool]], None], what: Path) -> Iterator[_Item]:
    """Run ``produce(emit)`` in a thread and yield what it emits (bounded queue, so at
    most a few files are held in memory).  ``emit`` returns False when the consumer
    stopped; errors of the thread are re-raised here as ModelError."""
    q: queue.Queue = queue.Queue(maxsize=6)
    stop = threading.Event()

    def emit(item: _Item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        try:
            produce(emit)
            emit(_END)  # type: ignore[arg-type]
        except BaseException as exc:  # handed to the consumer
            emit(exc)  # type: ignore[arg-type]

    thread = threading.Thread(target=run, name="faceedit-ict-reader", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                if isinstance(item, ModelError):
                    raise item
                if isinstance(item, _READ_ERRORS):
                    raise ModelError(f"cannot read face model source {what}: {item}") from item
                raise item
            yield item
    finally:
        stop.set()
        thread.join()


class _RandomAccess:
    """A directory or zip with its files' names, sizes and contents (names relative to the source)."""

    def __init__(self, path: Path):
        self.path = path
        self.sizes: dict[str, int] = {}
        self._zip: zipfile.ZipFile | None = None
        if path.is_dir():
            self._collect_dir()
        else:
            self._zip = zipfile.ZipFile(path)
            for info in self._zip.infolist():
                _check_member(path, info.filename, _zip_is_link(info))
                if not info.is_dir():
                    self.sizes[info.filename] = info.compress_size

    def _collect_dir(self) -> None:
        # shallowest first, at most 3 folders down (ICT-FaceKit-master/FaceXModel/ is 2),
        # so pointing at a big folder does not walk all of it
        for depth in range(4):
            hits = sorted(self.path.glob("*/" * depth + NEUTRAL))
            if hits:
                self._add_dir(PurePosixPath(hits[0].relative_to(self.path).as_posix()).parent)
                return

    def _add_dir(self, rel: PurePosixPath) -> None:
        for p in (self.path / rel).iterdir():
            if p.is_file():
                name = (rel / p.name).as_posix()
                self.sizes[name] = p.stat().st_size

    def read(self, name: str) -> bytes:
        if self._zip is not None:
            return self._zip.read(name)
        return (self.path / name).read_bytes()

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()


def _zip_is_link(info: zipfile.ZipInfo) -> bool:
    """A zip entry stored as a Unix symbolic link."""
    return (info.external_attr >> 16) & 0o170000 == 0o120000


def _check_member(archive: Path, name: str, is_link: bool) -> None:
    """Refuse an archive member that could reach outside the archive's folder when unpacked
    (an absolute name, a ``..`` part) or that is a link: a model archive holds plain files only.
    FaceEdit never unpacks to disk, but such an archive is not the ICT-FaceKit one."""
    if not name.strip("/"):
        raise ModelError(f"{archive} is refused: it has a member without a name (a damaged archive)")
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if name.startswith(("/", "\\")) or ".." in parts or (parts and parts[0].endswith(":")):
        raise ModelError(f"{archive} is refused: its member {name!r} points outside the archive's folder "
                         "(an absolute or '..' path); use the ICT-FaceKit archive as published")
    if is_link:
        raise ModelError(f"{archive} is refused: its member {name!r} is a link, not a file; a face model "
                         "archive holds plain files only (use the ICT-FaceKit archive as published)")


def _model_folder(names: Iterable[str], path: Path) -> str:
    """The folder (``""`` or ``"a/b/"``) holding the neutral mesh; the shallowest if several."""
    hits = sorted((n for n in names if n == NEUTRAL or n.endswith("/" + NEUTRAL)), key=lambda n: (n.count("/"), n))
    if not hits:
        raise ModelError(
            f"{path} does not contain the ICT Face Model: no {NEUTRAL} found "
            "(expected the FaceXModel/ folder of ICT-VGL/ICT-FaceKit)"
        )
    return hits[0][: -len(NEUTRAL)]


def _tar_items(path: Path, emit: Callable[[_Item], bool]) -> None:
    """Stream a tar's ``.obj``/``.json`` members in archive order (one sequential pass)."""

    class Counting(io.RawIOBase):
        def __init__(self, raw):
            self.raw, self.count = raw, 0

        def readable(self) -> bool:
            return True

        def readinto(self, b) -> int:
            n = self.raw.readinto(b)
            self.count += n or 0
            return n

    with open(path, "rb") as raw:
        counting = Counting(raw)
        buffered = io.BufferedReader(counting, buffer_size=1 << 20)
        with tarfile.open(fileobj=buffered, mode="r|*") as tf:
            for member in tf:
                _check_member(path, member.name, member.issym() or member.islnk())
                name = member.name[2:] if member.name.startswith("./") else member.name
                if not member.isfile() or not name.endswith((".obj", ".json")):
                    continue
                f = tf.extractfile(member)
                data = f.read() if f is not None else b""
                if not emit((name, data, _prepare(name, data), counting.count)):
                    return


# -- validation helpers -------------------------------------------------------------
@dataclass(frozen=True)
class _Index:
    expressions: tuple[str, ...]
    landmarks: np.ndarray


def _parse_index(data: bytes, where: str) -> _Index:
    try:
        index = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # ValueError: JSONDecodeError, 4300+ digits
        raise ModelError(f"{INDEX_FILE} in {where} is not valid JSON: {str(exc)[:200]}") from None
    if not isinstance(index, dict):
        raise ModelError(f"{INDEX_FILE} in {where} is not a JSON object")
    names = index.get("expressions")
    if not isinstance(names, list) or not names:
        raise ModelError(f"{INDEX_FILE} in {where} lists no expressions")
    bad = [n for n in names if not isinstance(n, str) or not n or "/" in n or "\\" in n]
    if bad:
        raise ModelError(f"{INDEX_FILE} in {where}: invalid expression names {bad[:5]}")
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ModelError(f"{INDEX_FILE} in {where} names these expressions twice: {', '.join(dupes)}")
    lms = index.get("idx_to_landmark_verts")
    if not isinstance(lms, list) or len(lms) != 68 or not all(
            isinstance(i, int) and not isinstance(i, bool) and abs(i) < 2**62 for i in lms):
        count = len(lms) if isinstance(lms, list) else 0
        raise ModelError(f"{INDEX_FILE} in {where} must list 68 integer landmark vertices, it lists {count}")
    return _Index(tuple(names), np.asarray(lms, np.int64))


def _required_objs(index: _Index) -> list[str]:
    return [NEUTRAL] + [f"identity{k:03d}.obj" for k in range(N_IDENTITY)] + [e + ".obj" for e in index.expressions]


def _check_present(available: set[str], index: _Index, where: str) -> None:
    missing_id = [f"identity{k:03d}.obj" for k in range(N_IDENTITY) if f"identity{k:03d}.obj" not in available]
    if missing_id:
        shown = ", ".join(missing_id[:5]) + (" ..." if len(missing_id) > 5 else "")
        raise ModelError(
            f"{where} lacks {len(missing_id)} of the {N_IDENTITY} identity OBJs (identity000-099.obj): {shown}"
        )
    missing = [e for e in index.expressions if e + ".obj" not in available]
    if missing:
        raise ModelError(f"expressions named in {INDEX_FILE} have no OBJ in {where}: {', '.join(missing)}")


class _Assembler:
    """Collects parsed OBJs and builds the FaceModel (all checks that need the data).

    ``eager``: check each OBJ against the neutral mesh as soon as it is added (the
    folder and zip readers read the neutral first, so bad input fails early).
    """

    def __init__(self, where: str, eager: bool = False):
        self.where = where
        self.eager = eager
        self.vertices: dict[str, np.ndarray] = {}  # basename -> (N,3) float64
        self.digest: dict[str, bytes] = {}
        self.topologies: dict[bytes, tuple] = {}  # digest -> parse_obj_topology(...)
        self.errors: dict[str, ModelError] = {}  # not eager: raised only if the file is needed

    def add(self, name: str, data: bytes, parts: _ObjParts) -> None:
        """Parse one OBJ (``parts`` from ``_split_obj(data)``)."""
        try:
            self._add(name, data, parts)
        except ModelError as exc:
            if self.eager:
                raise
            self.errors[name] = exc
            self.vertices[name] = np.zeros((0, 3))  # present, so the folder is still found

    def _add(self, name: str, data: bytes, parts: _ObjParts) -> None:
        self.vertices[name] = _parse_vertex_lines(parts.vertex_lines, name)
        self.digest[name] = parts.rest_digest
        if parts.rest_digest not in self.topologies:
            try:
                self.topologies[parts.rest_digest] = parse_obj_topology(data)
            except (ValueError, IndexError) as exc:
                raise ModelError(f"{name}: malformed face or texture coordinate lines ({exc})") from exc
        if self.eager and NEUTRAL in self.vertices:
            if name == NEUTRAL:
                self._check_neutral()
            else:
                self._check_file(name)

    def _check_neutral(self) -> None:
        n = self.vertices[NEUTRAL].shape[0]
        if n != N_VERTICES:
            raise ModelError(f"{NEUTRAL} has {n} vertices, the ICT Face Model Light has {N_VERTICES}")
        triangles, triangle_uvs, uv_coords, _groups, _materials = self.topologies[self.digest[NEUTRAL]]
        if triangles.size == 0 or triangles.min() < 0 or triangles.max() >= n:
            raise ModelError(f"{NEUTRAL}: face vertex indices missing or out of range")
        if triangle_uvs.min() < 0 or triangle_uvs.max() >= len(uv_coords):
            raise ModelError(f"{NEUTRAL}: texture coordinate indices missing or out of range")

    def _check_file(self, fname: str) -> None:
        """``fname`` has the neutral mesh's vertex count and faces."""
        n = self.vertices[NEUTRAL].shape[0]
        v = self.vertices[fname]
        if v.shape != (n, 3):
            raise ModelError(f"{fname} has {v.shape[0]} vertices, {NEUTRAL} has {n}: the files do not belong together")
        digest = self.digest[fname]
        if digest == self.digest[NEUTRAL]:
            return
        triangles = self.topologies[self.digest[NEUTRAL]][0]
        other = self.topologies[digest][0]
        if other.shape != triangles.shape:
            raise ModelError(
                f"{fname} has {len(other)} triangles, {NEUTRAL} has {len(triangles)}: the files do not belong together"
            )
        if not np.array_equal(other, triangles):
            raise ModelError(f"{fname} connects its vertices differently from {NEUTRAL}: the files do not belong together")

    def build(self, index: _Index, source: str) -> FaceModel:
        """The FaceModel of the neutral, the 100 identity OBJs and ``index``'s expressions."""
        for fname in _required_objs(index):
            if fname in self.errors:
                raise self.errors[fname]
        self._check_neutral()
        neutral = self.vertices[NEUTRAL]
        n = neutral.shape[0]
        triangles, triangle_uvs, uv_coords, _groups, _materials = self.topologies[self.digest[NEUTRAL]]
        if index.landmarks.min() < 0 or index.landmarks.max() >= n:
            raise ModelError(f"{INDEX_FILE}: landmark vertex index out of range (the mesh has {n} vertices)")

        def displacements(names: list[str]) -> np.ndarray:
            out = np.empty((len(names), n, 3), np.float32)
            for k, fname in enumerate(names):
                self._check_file(fname)
                np.subtract(self.vertices[fname], neutral, out=out[k], casting="same_kind")
            return out

        identity = displacements([f"identity{k:03d}.obj" for k in range(N_IDENTITY)])
        expression = displacements([e + ".obj" for e in index.expressions])
        if not (np.isfinite(neutral).all() and np.isfinite(identity).all() and np.isfinite(expression).all()):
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
            expression_names=index.expressions,
            triangles=triangles,
            uv_coords=uv_coords,
            triangle_uvs=triangle_uvs,
            landmark_vertices=index.landmarks,
            jawline_right=np.asarray(JAWLINE_RIGHT, np.int64),
            jawline_left=np.asarray(JAWLINE_LEFT, np.int64),
            jawline_right_extended=np.asarray(JAWLINE_RIGHT_EXTENDED, np.int64),
            jawline_left_extended=np.asarray(JAWLINE_LEFT_EXTENDED, np.int64),
            vertex_masks=masks,
            symmetry=ict_symmetry(neutral, triangles),
            source=source,
        )


# -- the reader ---------------------------------------------------------------------
def read_ict(source: str | Path, progress: Progress | None = None) -> FaceModel:
    """Read and validate the ICT Face Model Light from a directory, .zip or .tar.* -> FaceModel.

    ``progress(done, total, what)`` is called after each file is processed, with
    ``done``/``total`` in bytes of the source (see ``Progress``).
    Raises ModelError naming the file when anything is missing or inconsistent.
    """
    path = Path(source).expanduser()
    if not path.exists():
        raise ModelError(f"face model source not found: {path}")
    if not (path.is_dir() or path.is_file()):  # a pipe or device: reading could block for ever
        raise ModelError(f"{path} is not a folder or a file (a pipe or device); give the ICT Face Model "
                         "folder, .zip or .tar.* archive")
    try:
        if path.is_dir() or zipfile.is_zipfile(path):
            return _read_random_access(path, progress)
        if tarfile.is_tarfile(path):
            return _read_tar(path, progress)
    except ModelError as exc:
        if str(path) in str(exc):
            raise
        raise ModelError(f"{path}: {exc}") from exc  # a message about one file inside: name the source too
    except _READ_ERRORS as exc:
        raise ModelError(f"cannot read face model source {path}: {exc}") from exc
    raise ModelError(
        f"{path} is neither a folder, a .zip nor a .tar archive (.tar, .tar.gz, .tar.bz2, .tar.xz) "
        "of the ICT Face Model"
    )


def _read_random_access(path: Path, progress: Progress | None) -> FaceModel:
    src = _RandomAccess(path)
    try:
        folder = _model_folder(src.sizes, path)
        where = f"{path}" + (f" ({folder})" if folder else "")
        if folder + INDEX_FILE not in src.sizes:
            raise ModelError(f"the face model source {where} lacks {INDEX_FILE}")
        index = _parse_index(src.read(folder + INDEX_FILE), where)
        available = {n[len(folder):] for n in src.sizes if n.startswith(folder) and "/" not in n[len(folder):]}
        _check_present(available, index, where)
        wanted = _required_objs(index)
        total = sum(src.sizes[folder + w] for w in wanted)

        def produce(emit: Callable[[_Item], bool]) -> None:
            done = 0
            for w in wanted:
                data = src.read(folder + w)
                done += src.sizes[folder + w]
                if not emit((w, data, _prepare(w, data), done)):
                    return

        asm = _Assembler(where, eager=True)
        for name, data, parts, done in _background(produce, path):
            asm.add(name, data, parts)
            if progress:
                progress(done, total, name)
        origin = (path / folder) if path.is_dir() else path  # a folder: the one holding the files
        return asm.build(index, str(origin.resolve()))
    finally:
        src.close()


def _read_tar(path: Path, progress: Progress | None) -> FaceModel:
    total = path.stat().st_size
    by_folder: dict[str, _Assembler] = {}
    indexes: dict[str, bytes] = {}
    for name, data, parts, done in _background(lambda emit: _tar_items(path, emit), path):
        folder, _, base = name.rpartition("/")
        folder = folder + "/" if folder else ""
        if parts is None:
            if base == INDEX_FILE:
                indexes[folder] = data
        else:
            by_folder.setdefault(folder, _Assembler(str(path))).add(base, data, parts)
        if progress:
            progress(min(done, total), total, base)
    names = [f + base for f, asm in by_folder.items() for base in asm.vertices]
    folder = _model_folder(names, path)
    where = f"{path}" + (f" ({folder})" if folder else "")
    if folder not in indexes:
        raise ModelError(f"the face model source {where} lacks {INDEX_FILE}")
    index = _parse_index(indexes[folder], where)
    asm = by_folder[folder]
    _check_present(set(asm.vertices), index, where)
    if progress:
        progress(total, total, "")
    return asm.build(index, str(path.resolve()))
