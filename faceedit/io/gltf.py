"""glTF 2.0 binary (.glb) writer for an :class:`~faceedit.io.meshes.ExportMesh`, via pygltflib.

The format apart from what it stores: one glTF mesh with one primitive per
:class:`~faceedit.io.meshes.MeshPart`, each with ``POSITION``, ``NORMAL`` (unit, computed on the
shared vertices so seams shade smoothly) and ``TEXCOORD_0`` + an embedded PNG
``baseColorTexture`` (textured parts) or ``COLOR_0`` (parts with per-vertex colours) or a plain
``baseColorFactor``.  Vertices are split along UV seams.  When the mesh carries
:class:`~faceedit.io.meshes.MorphTargets`, ``POSITION`` is their ``base`` and every primitive has
one morph target per shape (``POSITION`` and ``NORMAL`` deltas as sparse accessors: only the
vertices a shape moves by more than :data:`POSITION_EPS_CM` / whose normal turns by more than
:data:`NORMAL_EPS` are stored), the names in ``mesh.extras.targetNames`` and the current weights
as ``mesh.weights``.  Data stay in the model's cm; the one node scales them by 0.01 to glTF's
metres.  See docs/FILE_FORMATS.md for the layout.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: a vertex enters a shape's sparse POSITION target when the shape moves it by more than this
#: (cm, max over x/y/z): 1 um, 10x above the rounding of ICT's 6-decimal OBJ files (~1e-6..1e-5
#: cm, the bulk of the tiny deltas) and ~1/100 px on a 2000 px render of the face
POSITION_EPS_CM = 1e-4
#: same for the NORMAL target (unit-vector components: 1e-3 ~ 0.06 degrees)
NORMAL_EPS = 1e-3
#: node scale: model cm -> glTF metres
CM_TO_M = 0.01

_FLOAT, _U8, _U16, _U32 = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


@dataclass
class _Binary:
    """The GLB's one binary buffer, built view by view (each view 4-byte aligned)."""

    chunks: list[bytes] = field(default_factory=list)
    size: int = 0

    def add(self, gltf, data: bytes, target: int | None = None) -> int:
        import pygltflib as g

        pad = (-self.size) % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data), target=target))
        self.chunks.append(data)
        self.size += len(data)
        return len(gltf.bufferViews) - 1

    def blob(self) -> bytes:
        tail = b"\0" * ((-self.size) % 4)
        return b"".join(self.chunks) + tail


def _accessor(gltf, binary: _Binary, array: np.ndarray, kind: str, component: int, target: int | None,
              minmax: bool = False, normalized: bool = False) -> int:
    """A dense accessor over ``array`` (n, k) or (n,) -> its index."""
    import pygltflib as g

    dtype = {_FLOAT: "<f4", _U8: "u1", _U16: "<u2", _U32: "<u4"}[component]
    a = np.ascontiguousarray(array, dtype=dtype)
    acc = g.Accessor(bufferView=binary.add(gltf, a.tobytes(), target), componentType=component,
                     normalized=normalized or None, count=int(a.shape[0]), type=kind, byteOffset=None)
    if minmax:
        flat = a.reshape(a.shape[0], -1)
        acc.min = flat.min(0).astype(float).tolist()
        acc.max = flat.max(0).astype(float).tolist()
    gltf.accessors.append(acc)
    return len(gltf.accessors) - 1


def _delta_accessor(gltf, binary: _Binary, delta: np.ndarray, rows: np.ndarray, minmax: bool) -> int:
    """A morph-target accessor (VEC3 float, ``len(delta)`` elements) holding ``delta`` at ``rows`` and
    0 elsewhere: sparse over an implicit zero buffer, or dense when that is smaller (a shape
    moving nearly every vertex); no data at all for a shape that moves none of these vertices."""
    import pygltflib as g

    n = int(delta.shape[0])
    index_type, index_size = (_U16, 2) if n <= 65535 else (_U32, 4)
    if rows.size * (12 + index_size) >= 12 * n:
        full = np.zeros((n, 3), np.float32)
        full[rows] = delta[rows]
        return _accessor(gltf, binary, full, "VEC3", _FLOAT, None, minmax)
    acc = g.Accessor(componentType=_FLOAT, count=n, type="VEC3", byteOffset=None)
    if rows.size:
        values = np.ascontiguousarray(delta[rows], "<f4")
        idx = rows.astype("<u2" if index_type == _U16 else "<u4")
        acc.sparse = g.Sparse(count=int(rows.size),
                              indices=g.AccessorSparseIndices(bufferView=binary.add(gltf, idx.tobytes()),
                                                              componentType=index_type, byteOffset=None),
                              values=g.AccessorSparseValues(bufferView=binary.add(gltf, values.tobytes()),
                                                            byteOffset=None))
    if minmax:
        # over every element, the implicit zeros included (when some vertex is left out)
        lo = values.min(0) if rows.size else np.zeros(3, np.float32)
        hi = values.max(0) if rows.size else np.zeros(3, np.float32)
        if rows.size < n:
            lo, hi = np.minimum(lo, 0), np.maximum(hi, 0)
        acc.min = lo.astype(float).tolist()
        acc.max = hi.astype(float).tolist()
    gltf.accessors.append(acc)
    return len(gltf.accessors) - 1


def _png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def _material(gltf, binary: _Binary, part) -> int:
    """The part's PBR material (texture, vertex colours (white factor) or its plain colour)."""
    import pygltflib as g

    pbr = g.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=0.9)
    if part.textured:
        gltf.images.append(g.Image(bufferView=binary.add(gltf, _png(part.texture)), mimeType="image/png",
                                   name=part.name))
        if not gltf.samplers:
            gltf.samplers.append(g.Sampler(magFilter=9729, minFilter=9987, wrapS=33071, wrapT=33071))
        gltf.textures.append(g.Texture(sampler=0, source=len(gltf.images) - 1))
        pbr.baseColorTexture = g.TextureInfo(index=len(gltf.textures) - 1)
        pbr.baseColorFactor = [1.0, 1.0, 1.0, 1.0]
    elif part.vertex_colors is not None:
        pbr.baseColorFactor = [1.0, 1.0, 1.0, 1.0]
    else:
        pbr.baseColorFactor = [*(np.asarray(part.color, np.float64) / 255.0).tolist(), 1.0]
    gltf.materials.append(g.Material(name=part.name, pbrMetallicRoughness=pbr, doubleSided=False))
    return len(gltf.materials) - 1


def split_part(part) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """The glTF vertices of one part: ``vertex_ids`` (M,) into the shared vertices, ``uv`` (M,2)
    glTF texture coordinates (origin top-left) or None, ``triangles`` (F,3) ids into the M."""
    from faceedit.render.texture import unweld_uv

    tris = np.asarray(part.triangles, np.int64)
    if part.textured:
        vid, uvid, new_tris = unweld_uv(tris, np.asarray(part.triangle_uvs, np.int64))
        uv = np.asarray(part.uv, np.float64)[uvid]
        return vid, np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1), new_tris
    vid, inverse = np.unique(tris, return_inverse=True)
    return vid, None, inverse.reshape(-1, 3)


def _max_abs(x: np.ndarray) -> np.ndarray:
    """max |x| over the last axis of size 3 (..., 3) -> (...) (numpy's reduce over a 3-wide axis is slow)."""
    return np.maximum(np.maximum(np.abs(x[..., 0]), np.abs(x[..., 1])), np.abs(x[..., 2]))


def _vertex_sums(face_normals: np.ndarray, triangles: np.ndarray, n: int) -> np.ndarray:
    """Area-weighted (unnormalized) vertex normals (n,3) float64 from the triangles' cross products."""
    out = np.zeros((n, 3))
    flat = triangles.ravel()
    for d in range(3):
        out[:, d] = np.bincount(flat, weights=np.repeat(face_normals[:, d], 3), minlength=n)
    return out


def _cross(v: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a = v[triangles[:, 0]]
    return np.cross(v[triangles[:, 1]] - a, v[triangles[:, 2]] - a)


def _unit(x: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(x, axis=1, keepdims=True)
    return np.where(length > 1e-12, x / np.maximum(length, 1e-30), (0.0, 0.0, 1.0))


def target_normal_deltas(base: np.ndarray, deltas: np.ndarray, triangles: np.ndarray,
                         moved: list[np.ndarray]) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Unit vertex normals of ``base`` (N,3) cm over ``triangles`` (F,3) (area-weighted, as
    ``faceedit.render.texture.vertex_normals``; vertices in no triangle (0,0,1)) -> (N,3) float32,
    and per shape k the change of those normals when ``deltas[k]`` (N,3) is added at weight 1:
    (vertex ids (n,), changes (n,3) float32).  ``moved[k]`` are the vertices shape k moves; only
    the triangles touching them are re-evaluated."""
    n = len(base)
    v = np.asarray(base, np.float64)
    fn = _cross(v, triangles)
    sums = _vertex_sums(fn, triangles, n)
    normals = _unit(sums)
    out = []
    if moved:
        from scipy import sparse

        f = len(triangles)
        incidence = sparse.csr_matrix((np.ones(3 * f, np.float32), triangles.ravel(), np.arange(0, 3 * f + 1, 3)),
                                      shape=(f, n))  # (F,N): 1 at each triangle's corners
    touched = np.zeros(n, bool)
    for k, rows in enumerate(moved):
        if not rows.size:
            out.append((rows, np.zeros((0, 3), np.float32)))
            continue
        hit = np.zeros(n, np.float32)
        hit[rows] = 1.0
        near = np.flatnonzero(incidence @ hit)  # the triangles with a moved corner
        tris = triangles[near]
        vk = v.copy()
        vk[rows] += deltas[k][rows]
        change = _vertex_sums(_cross(vk, tris) - fn[near], tris, n)
        touched[:] = False
        touched[tris.ravel()] = True
        ids = np.flatnonzero(touched)
        out.append((ids, (_unit(sums[ids] + change[ids]) - normals[ids]).astype(np.float32)))
    return normals.astype(np.float32), out


def glb_bytes(mesh) -> bytes:
    """``mesh`` (an :class:`~faceedit.io.meshes.ExportMesh`, checked) -> the .glb file's bytes."""
    import pygltflib as g

    mesh.check()
    morph = mesh.morph
    base = np.asarray(mesh.vertices if morph is None else morph.base, np.float64)
    all_tris = np.concatenate([np.asarray(p.triangles, np.int64) for p in mesh.parts])
    gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="FaceEdit"))
    binary = _Binary()
    if morph is not None:
        deltas = np.asarray(morph.deltas, np.float32)
        moves = _max_abs(deltas) > POSITION_EPS_CM  # (K,N): decided per model vertex, so the
        pos_rows = [np.flatnonzero(r) for r in moves]     # copies along UV seams never tear apart
        normals, nrm_changes = target_normal_deltas(base, deltas, all_tris, pos_rows)
        nrm_full = np.zeros_like(deltas)  # (K,N,3): the normal changes above NORMAL_EPS
        for k, (ids, change) in enumerate(nrm_changes):
            big = _max_abs(change) > NORMAL_EPS
            nrm_full[k, ids[big]] = change[big]
        nrm_moves = _max_abs(nrm_full) > 0
    else:
        normals, _ = target_normal_deltas(base, None, all_tris, [])
    primitives = []
    for part in mesh.parts:
        vid, uv, tris = split_part(part)
        attrs = g.Attributes(
            POSITION=_accessor(gltf, binary, base[vid], "VEC3", _FLOAT, _ARRAY_BUFFER, minmax=True),
            NORMAL=_accessor(gltf, binary, normals[vid], "VEC3", _FLOAT, _ARRAY_BUFFER))
        if uv is not None:
            attrs.TEXCOORD_0 = _accessor(gltf, binary, uv, "VEC2", _FLOAT, _ARRAY_BUFFER)
        elif part.vertex_colors is not None:
            col = np.asarray(part.vertex_colors, np.uint8)[vid]
            rgba = np.concatenate([col, np.full((len(col), 1), 255, np.uint8)], axis=1)
            attrs.COLOR_0 = _accessor(gltf, binary, rgba, "VEC4", _U8, _ARRAY_BUFFER, normalized=True)
        index_type = _U16 if len(vid) <= 65535 else _U32
        prim = g.Primitive(attributes=attrs, material=_material(gltf, binary, part), mode=4,
                           indices=_accessor(gltf, binary, tris.reshape(-1), "SCALAR", index_type,
                                             _ELEMENT_ARRAY_BUFFER))
        if morph is not None:
            for k in range(len(pos_rows)):
                nd = nrm_full[k][vid]
                prim.targets.append(g.Attributes(
                    POSITION=_delta_accessor(gltf, binary, deltas[k][vid], np.flatnonzero(moves[k][vid]), minmax=True),
                    NORMAL=_delta_accessor(gltf, binary, nd, np.flatnonzero(nrm_moves[k][vid]), minmax=False)))
        primitives.append(prim)
    gmesh = g.Mesh(name="face", primitives=primitives)
    if morph is not None:
        gmesh.weights = [float(w) for w in morph.weights]
        gmesh.extras = {"targetNames": list(morph.names)}
    gltf.meshes.append(gmesh)
    gltf.nodes.append(g.Node(name="face", mesh=0, scale=[CM_TO_M] * 3))
    gltf.scenes.append(g.Scene(nodes=[0]))
    gltf.scene = 0
    blob = binary.blob()
    gltf.buffers.append(g.Buffer(byteLength=len(blob)))
    gltf.set_binary_blob(blob)
    return b"".join(gltf.save_to_bytes())


def write_glb(path: str | Path, mesh) -> list[Path]:
    """Write ``mesh`` as ``path`` (.glb) atomically; returns ``[path]``."""
    from faceedit.io.meshes import atomic_write_bytes

    return [atomic_write_bytes(path, glb_bytes(mesh))]
