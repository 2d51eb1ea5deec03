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
#: same for the NORMAL target (unit-vector components): 2e-3 changes diffuse shading by at most
#: half an 8-bit grey level
NORMAL_EPS = 2e-3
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


@dataclass
class _Pool:
    """Many accessors' data in one buffer view (the sparse indices, or the sparse values, of all
    morph targets): fewer views, a smaller and faster JSON.  ``refs`` are the objects whose
    ``bufferView`` is set when the pool is written."""

    chunks: list[bytes] = field(default_factory=list)
    size: int = 0
    refs: list = field(default_factory=list)

    def put(self, data: bytes, ref) -> int:
        pad = (-self.size) % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        offset = self.size
        self.chunks.append(data)
        self.size += len(data)
        self.refs.append(ref)
        return offset

    def write(self, gltf, binary: _Binary) -> None:
        if not self.refs:
            return
        view = binary.add(gltf, b"".join(self.chunks))
        for ref in self.refs:
            ref.bufferView = view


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


def _delta_accessor(gltf, binary: _Binary, pools: tuple[_Pool, _Pool], delta: np.ndarray, rows: np.ndarray,
                    minmax: bool) -> int:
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
        indices = g.AccessorSparseIndices(componentType=index_type)
        indices.byteOffset = pools[0].put(idx.tobytes(), indices)
        vals = g.AccessorSparseValues()
        vals.byteOffset = pools[1].put(values.tobytes(), vals)
        acc.sparse = g.Sparse(count=int(rows.size), indices=indices, values=vals)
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
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG", compress_level=1)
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
    """Area-weighted (unnormalized) vertex normals (n,3) float64: each triangle's cross product
    (F,3) added to its corners (F,3) (ids below ``n``)."""
    out = np.zeros((n, 3))
    flat = triangles.ravel()
    for d in range(3):
        out[:, d] = np.bincount(flat, weights=np.repeat(face_normals[:, d], 3), minlength=n)
    return out


def _cross(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    return np.cross(p1 - p0, p2 - p0)


def _unit(x: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.where(length > 1e-12, x / np.maximum(length, 1e-30), (0.0, 0.0, 1.0))


def vertex_normal_targets(base: np.ndarray, deltas: np.ndarray | None, triangles: np.ndarray,
                          moved: np.ndarray | None = None, eps: float = 0.0
                          ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Unit vertex normals of ``base`` (N,3) cm over ``triangles`` (F,3) (area-weighted, as
    ``faceedit.render.texture.vertex_normals``; vertices in no triangle (0,0,1)) -> (N,3) float32,
    each shape's change of them, ``deltas`` (K,N,3) cm added at weight 1 -> (K,N,3) float32 (kept
    where a component changes by more than ``eps``, zero elsewhere; None without deltas), and where
    it was kept (K,N) bool.  ``moved`` (K,N) bool: the vertices each shape moves (default: its
    non-zero deltas); only the triangles with a moved corner are re-evaluated for a shape."""
    n = len(base)
    v = np.asarray(base, np.float64)
    tris = np.asarray(triangles, np.int64)
    fn = _cross(v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]])
    sums = _vertex_sums(fn, tris, n)
    normals = _unit(sums)
    if deltas is None:
        return normals.astype(np.float32), None, None
    from scipy import sparse

    f = len(tris)
    d = np.asarray(deltas, np.float32)
    incidence = sparse.csr_matrix((np.ones(3 * f, np.float32), tris.ravel(), np.arange(0, 3 * f + 1, 3)),
                                  shape=(f, n))  # (F,N): 1 at each triangle's corners
    if moved is None:
        moved = _max_abs(d) > 0
    v32 = v.astype(np.float32)  # the moved positions in float32: ~1e-6 on the unit normals
    out = np.zeros(d.shape, np.float32)
    kept = np.zeros(d.shape[:2], bool)
    touched = np.zeros(n, bool)
    for k in range(len(d)):
        near = np.flatnonzero(incidence @ moved[k].astype(np.float32))  # triangles with a moved corner
        if not near.size:
            continue
        t = tris[near]
        vk = v32 + d[k]
        change = _vertex_sums(_cross(vk[t[:, 0]], vk[t[:, 1]], vk[t[:, 2]]) - fn[near], t, n)
        touched[:] = False
        touched[t.ravel()] = True
        ids = np.flatnonzero(touched)
        dn = _unit(sums[ids] + change[ids]) - normals[ids]
        big = _max_abs(dn) > eps
        out[k, ids[big]] = dn[big]
        kept[k, ids[big]] = True
    return normals.astype(np.float32), out, kept


def glb_bytes(mesh) -> bytes:
    """``mesh`` (an :class:`~faceedit.io.meshes.ExportMesh`, checked) -> the .glb file's bytes."""
    import pygltflib as g

    mesh.check()
    morph = mesh.morph
    base = np.asarray(mesh.vertices if morph is None else morph.base, np.float64)
    all_tris = np.concatenate([np.asarray(p.triangles, np.int64) for p in mesh.parts])
    gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="FaceEdit"))
    binary = _Binary()
    pools = (_Pool(), _Pool())
    if morph is not None:
        deltas = np.asarray(morph.deltas, np.float32)
        # (K,N): decided per model vertex, so the copies along UV seams never tear apart
        moves = _max_abs(deltas) > POSITION_EPS_CM
        kept = np.where(moves[:, :, None], deltas, np.float32(0))
        normals, nrm_full, nrm_moves = vertex_normal_targets(base, kept, all_tris, moves, NORMAL_EPS)
    else:
        normals, _, _ = vertex_normal_targets(base, None, all_tris)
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
            for k in range(len(deltas)):
                nd = nrm_full[k][vid]
                prim.targets.append(g.Attributes(
                    POSITION=_delta_accessor(gltf, binary, pools, kept[k][vid], np.flatnonzero(moves[k][vid]),
                                              minmax=True),
                    NORMAL=_delta_accessor(gltf, binary, pools, nd, np.flatnonzero(nrm_moves[k][vid]),
                                            minmax=False)))
        primitives.append(prim)
    gmesh = g.Mesh(name="face", primitives=primitives)
    if morph is not None:
        gmesh.weights = [float(w) for w in morph.weights]
        gmesh.extras = {"targetNames": list(morph.names)}
    for pool in pools:
        pool.write(gltf, binary)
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
