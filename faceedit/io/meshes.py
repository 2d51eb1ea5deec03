"""Write fitted meshes: Wavefront OBJ (+ MTL + PNG texture), PLY (vertex colours), glTF binary (GLB,
``faceedit.io.gltf``: with normals and, when the mesh carries them, named morph targets).

Every file is written atomically (a temporary file beside it, then a rename), so an
interrupted export never leaves a half-written file under the final name.  Units are the
model's (cm), axes +y up, +z toward the viewer.

A mesh to export is an :class:`ExportMesh`: shared vertices and one or more :class:`MeshPart`
(e.g. the textured skin and the eyes/mouth interior with per-vertex colours), optionally with
:class:`MorphTargets` (the expression shapes, which only the GLB stores).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError
from faceedit.io.atomic import atomic_write

#: the mesh formats FaceEdit writes, by file suffix: the one list `faceedit fit --help` and
#: every error message show
MESH_SUFFIXES = (".obj", ".ply", ".glb")


class MeshExportError(FaceEditError):
    """A mesh cannot be written (unknown format, unwritable folder, inconsistent arrays)."""


@dataclass
class MeshPart:
    """Triangles (F,3) ids into the shared vertices; optionally textured: ``uv`` (T,2) in [0,1]
    (v up), ``triangle_uvs`` (F,3) ids into ``uv`` and ``texture`` (H,W,3) uint8 (row 0 at v = 1).
    Without a texture: ``vertex_colors`` (N,3) uint8, one colour per shared vertex (only the part's
    own vertices matter), else the plain ``color`` (3,) uint8."""

    name: str
    triangles: np.ndarray
    uv: np.ndarray | None = None
    triangle_uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    color: tuple[int, int, int] = (200, 170, 150)
    vertex_colors: np.ndarray | None = None

    @property
    def textured(self) -> bool:
        return self.texture is not None and self.uv is not None and self.triangle_uvs is not None


@dataclass
class MorphTargets:
    """Named shapes on the shared vertices: ``base`` (N,3) cm the mesh at all weights 0,
    ``deltas`` (K,N,3) cm each shape's displacement, ``names`` (K,), ``weights`` (K,) the current
    ones, so the mesh shown is ``base + weights @ deltas`` (the ExportMesh's ``vertices``)."""

    base: np.ndarray
    deltas: np.ndarray
    names: tuple[str, ...]
    weights: np.ndarray


@dataclass
class ExportMesh:
    """``vertices`` (N,3) cm shared by ``parts``; ``morph`` the shapes the GLB stores as morph
    targets (None: a static mesh)."""

    vertices: np.ndarray
    parts: list[MeshPart] = field(default_factory=list)
    morph: MorphTargets | None = None

    def check(self) -> None:
        """Raise MeshExportError when the arrays do not fit together."""
        v = np.asarray(self.vertices)
        if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
            raise MeshExportError(f"vertices must be a finite (N, 3) array, got {v.shape}")
        if not self.parts:
            raise MeshExportError("the mesh has no triangles to export")
        for p in self.parts:
            t = np.asarray(p.triangles)
            if t.ndim != 2 or t.shape[1] != 3 or (t.size and (t.min() < 0 or t.max() >= len(v))):
                raise MeshExportError(f"part {p.name!r}: triangles must be (F, 3) ids below {len(v)}")
            if p.textured:
                tu = np.asarray(p.triangle_uvs)
                if tu.shape != t.shape or tu.min() < 0 or tu.max() >= len(p.uv):
                    raise MeshExportError(f"part {p.name!r}: triangle_uvs must match the triangles and the uv array")
                tex = np.asarray(p.texture)
                if tex.ndim != 3 or tex.shape[2] != 3 or tex.dtype != np.uint8:
                    raise MeshExportError(f"part {p.name!r}: the texture must be an (H, W, 3) uint8 image")
            elif p.vertex_colors is not None:
                c = np.asarray(p.vertex_colors)
                if c.shape != v.shape or c.dtype != np.uint8:
                    raise MeshExportError(f"part {p.name!r}: vertex_colors must be ({len(v)}, 3) uint8")
        if self.morph is not None:
            self._check_morph(v)

    def _check_morph(self, v: np.ndarray) -> None:
        m = self.morph
        base = np.asarray(m.base)
        d = np.asarray(m.deltas)
        w = np.asarray(m.weights, np.float64).ravel()
        k = len(m.names)
        if base.shape != v.shape or d.shape != (k, *v.shape) or w.shape != (k,) or len(set(m.names)) != k:
            raise MeshExportError(f"morph targets must be a ({len(v)}, 3) base, ({k}, {len(v)}, 3) deltas and "
                                  f"{k} distinct names and weights, got {base.shape}, {d.shape}, {w.shape}")
        if not (np.isfinite(base).all() and np.isfinite(d).all() and np.isfinite(w).all()):
            raise MeshExportError("morph targets must be finite")


# -- atomic writing -----------------------------------------------------------------------------
def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "wb") as f:
            f.write(data)
    except OSError as exc:
        raise MeshExportError(f"cannot write {path}: {exc.strerror or exc}. Choose another folder.") from exc
    return path


def _png_bytes(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG")
    return buf.getvalue()


def _rows(fmt: str, arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    if len(arr):
        np.savetxt(buf, arr, fmt=fmt)
    return buf.getvalue()


def _vertex_rows(mesh: ExportMesh, v: np.ndarray) -> bytes:
    """The OBJ ``v`` lines: positions, plus ``r g b`` when a part has per-vertex colours."""
    if not any(p.vertex_colors is not None and not p.textured for p in mesh.parts):
        return _rows("v %.6f %.6f %.6f", v)
    rgb = vertex_colors_of(mesh).astype(np.float64) / 255.0
    return _rows("v %.6f %.6f %.6f %.4f %.4f %.4f", np.concatenate([v, rgb], axis=1))


# -- OBJ -------------------------------------------------------------------------------------
def write_obj(path: str | Path, mesh: ExportMesh) -> list[Path]:
    """Write ``path`` (.obj), ``<stem>.mtl`` and ``<stem>_<part>.png`` per textured part.

    Vertex normals are written too (smooth shading in viewers); when a part has per-vertex
    colours, every ``v`` line carries ``r g b`` in [0, 1] (the common OBJ extension read by
    Blender, MeshLab and trimesh; textured parts' vertices get their texture's colour).  Returns
    the paths written (the OBJ last, so it never refers to files that do not exist yet).
    """
    from faceedit.render.texture import vertex_normals

    mesh.check()
    path = Path(path)
    stem = path.stem
    v = np.asarray(mesh.vertices, np.float64)
    all_tris = np.concatenate([np.asarray(p.triangles, np.int64) for p in mesh.parts])
    normals = vertex_normals(v, all_tris)
    written: list[Path] = []
    mtl = ["# FaceEdit materials"]
    for p in mesh.parts:
        mtl += ["", f"newmtl {p.name}", "Ka 1 1 1", "Ks 0 0 0", "illum 1"]
        if p.textured:
            tex_name = f"{stem}_{p.name}.png"
            written.append(atomic_write_bytes(path.with_name(tex_name), _png_bytes(p.texture)))
            mtl += ["Kd 1 1 1", f"map_Kd {tex_name}"]
        elif p.vertex_colors is not None:
            mtl.append("Kd 1 1 1")
        else:
            c = np.asarray(p.color, np.float64) / 255.0
            mtl.append(f"Kd {c[0]:.4f} {c[1]:.4f} {c[2]:.4f}")
    mtl_path = path.with_name(stem + ".mtl")
    written.append(atomic_write_bytes(mtl_path, ("\n".join(mtl) + "\n").encode()))
    out = [f"# FaceEdit mesh: {len(v)} vertices, {len(all_tris)} triangles, units cm, +y up\n".encode(),
           f"mtllib {mtl_path.name}\n".encode(), b"o face\n",
           _vertex_rows(mesh, v), _rows("vn %.5f %.5f %.5f", normals)]
    uv_offset = 0
    for p in mesh.parts:
        tris = np.asarray(p.triangles, np.int64) + 1
        out.append(f"g {p.name}\nusemtl {p.name}\n".encode())
        if p.textured:
            uv = np.asarray(p.uv, np.float64)
            out.append(_rows("vt %.6f %.6f", uv))
            tuv = np.asarray(p.triangle_uvs, np.int64) + 1 + uv_offset
            uv_offset += len(uv)
            face = np.stack([tris[:, 0], tuv[:, 0], tris[:, 0], tris[:, 1], tuv[:, 1], tris[:, 1],
                             tris[:, 2], tuv[:, 2], tris[:, 2]], axis=1)
            out.append(_rows("f %d/%d/%d %d/%d/%d %d/%d/%d", face))
        else:
            face = np.stack([tris[:, 0], tris[:, 0], tris[:, 1], tris[:, 1], tris[:, 2], tris[:, 2]], axis=1)
            out.append(_rows("f %d//%d %d//%d %d//%d", face))
    written.append(atomic_write_bytes(path, b"".join(out)))
    return written


# -- colours per vertex (PLY) --------------------------------------------------------------------
def vertex_colors_of(mesh: ExportMesh) -> np.ndarray:
    """Per-vertex colours (N,3) uint8: textured parts sample their texture at each vertex's UVs
    (averaged over the corners that use the vertex), other parts use their vertex colours or their
    colour."""
    n = len(mesh.vertices)
    acc = np.zeros((n, 3))
    cnt = np.zeros(n)
    for p in mesh.parts:
        tris = np.asarray(p.triangles, np.int64).ravel()
        if p.textured:
            tex = np.asarray(p.texture)
            h, w = tex.shape[:2]
            uv = np.asarray(p.uv, np.float64)[np.asarray(p.triangle_uvs, np.int64).ravel()]
            cols = np.clip(np.rint(uv[:, 0] * w - 0.5), 0, w - 1).astype(np.int64)
            rows = np.clip(np.rint((1.0 - uv[:, 1]) * h - 0.5), 0, h - 1).astype(np.int64)
            c = tex[rows, cols].astype(np.float64)
        elif p.vertex_colors is not None:
            c = np.asarray(p.vertex_colors, np.float64)[tris]
        else:
            c = np.broadcast_to(np.asarray(p.color, np.float64), (len(tris), 3))
        np.add.at(acc, tris, c)
        np.add.at(cnt, tris, 1.0)
    out = np.full((n, 3), 128, np.uint8)
    used = cnt > 0
    out[used] = np.clip(np.rint(acc[used] / cnt[used, None]), 0, 255).astype(np.uint8)
    return out


def write_ply(path: str | Path, mesh: ExportMesh) -> list[Path]:
    """Binary little-endian PLY with float32 positions and unit normals, uchar RGB colours and all
    triangles."""
    from faceedit.render.texture import vertex_normals

    mesh.check()
    v = np.asarray(mesh.vertices, np.float32)
    col = vertex_colors_of(mesh)
    tris = np.concatenate([np.asarray(p.triangles, np.int32) for p in mesh.parts])
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment FaceEdit mesh, units cm, +y up\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {len(tris)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    vrec = np.zeros(len(v), dtype=[("p", "<f4", 3), ("n", "<f4", 3), ("c", "u1", 3)])
    vrec["p"] = v
    vrec["n"] = vertex_normals(np.asarray(mesh.vertices, np.float64), tris.astype(np.int64))
    vrec["c"] = col
    frec = np.zeros(len(tris), dtype=[("n", "u1"), ("i", "<i4", 3)])
    frec["n"] = 3
    frec["i"] = tris
    return [atomic_write_bytes(path, header + vrec.tobytes() + frec.tobytes())]


def mesh_format_for(path: str | Path) -> str:
    """The suffix (one of ``MESH_SUFFIXES``) ``save_mesh`` writes ``path`` as; MeshExportError
    naming the file otherwise (check before long work, as ``faceedit fit --mesh`` does)."""
    suffix = Path(path).suffix.lower()
    if suffix in MESH_SUFFIXES:
        return suffix
    hint = " (glTF is written in its binary form, .glb)" if suffix == ".gltf" else ""
    raise MeshExportError(f"{path}: cannot write a mesh as {suffix or 'a file without suffix'}; "
                          f"use one of {', '.join(MESH_SUFFIXES)}{hint}")


def save_mesh(path: str | Path, mesh: ExportMesh) -> list[Path]:
    """Write ``mesh`` in the format of ``path``'s suffix (``MESH_SUFFIXES``: .obj, .ply, .glb).
    Returns the files written."""
    path = Path(path)
    suffix = mesh_format_for(path)
    if suffix == ".obj":
        return write_obj(path, mesh)
    if suffix == ".ply":
        return write_ply(path, mesh)
    from faceedit.io.gltf import write_glb

    return write_glb(path, mesh)
