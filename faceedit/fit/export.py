"""Write a fitted face: the mesh in model space, the result as JSON, an overlay on the photo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError
from faceedit.fit.result import FitResult
from faceedit.io.atomic import atomic_write


def face_texture(model, result: FitResult, photo: np.ndarray):
    """What the editor's 3D view and every mesh export show: the photo (H,W,3) uint8 projected
    onto the fitted mesh (the fit's own expression and pose) and filled
    (``faceedit.render.fill.filled_skin_and_interior`` over ``faceedit.precompute.texture_atlas``)
    -> (skin ``ProjectedTexture`` (UV tiles 0-1), per-vertex colours (N,3) uint8 of the eyes and
    mouth interior)."""
    from faceedit.precompute import texture_atlas
    from faceedit.render.fill import filled_skin_and_interior

    interior, occluders = texture_triangles(model)
    v = result.cached_mesh_vertices(model)
    return filled_skin_and_interior(photo, v, result.pose, atlas=texture_atlas(model), interior=interior,
                                    occluders=occluders)


def texture_triangles(model) -> tuple[np.ndarray, np.ndarray]:
    """The triangles :func:`face_texture` projects with -> (interior (F_i,3) vertex ids: eyeballs and
    mouth interior, occluders (F_o,3): skin then interior), int64, made once per model (cached on it:
    they depend on the model only; read-only)."""
    hit = model._cache.get(_TEXTURE_TRIANGLES_KEY)
    if hit is None:
        from faceedit.render.atlas import interior_triangles, skin_triangles

        tris = np.asarray(model.triangles, np.int64)
        interior = np.ascontiguousarray(tris[interior_triangles(model)])
        occluders = np.ascontiguousarray(np.concatenate([tris[skin_triangles(model)], interior]))
        for a in (interior, occluders):
            a.flags.writeable = False
        hit = model._cache[_TEXTURE_TRIANGLES_KEY] = (interior, occluders)
    return hit


_TEXTURE_TRIANGLES_KEY = "fit.export.texture_triangles"


def expression_targets(model, identity: np.ndarray, expression: np.ndarray):
    """The model's expression shapes as :class:`faceedit.io.meshes.MorphTargets` on this identity:
    ``base`` (N,3) cm the identity with every expression weight 0, ``deltas`` (K,N,3) cm each
    shape at weight 1 minus the base, ``names`` the model's (ARKit-named) shapes, ``weights``
    (K,) = ``expression``.  For ICT's linear model the deltas are its expression basis itself
    (added to any identity); a model with an identity-specific expression basis gives its own
    differences."""
    from faceedit.io.meshes import MorphTargets

    base = model.vertices(identity, None)
    basis = getattr(model, "expression_basis", None)
    if basis is not None:
        deltas = np.asarray(basis, np.float32)
    else:
        eye = np.eye(model.n_expression)
        deltas = np.stack([model.vertices(identity, e) - base for e in eye])
    return MorphTargets(base=base, deltas=deltas, names=tuple(model.expression_names),
                        weights=np.asarray(expression, np.float64).ravel().copy())


def fitted_mesh(model, result: FitResult, photo: np.ndarray | None = None, *, texture=None,
                expression: np.ndarray | None = None, interior: bool = True):
    """The fitted face as every export writes it -> :class:`faceedit.io.meshes.ExportMesh`:
    ``vertices`` (N,3) cm the fitted identity with ``expression`` (default the fit's (53,)
    weights); part ``skin`` (face + head/neck) textured with the filled photo texture, part
    ``interior`` (eyeballs, teeth, gums, tongue, mouth socket; unless ``interior=False``) with
    per-vertex colours from the same fill; the expression shapes as morph targets (the GLB
    keeps them, with ``expression`` as the current weights).

    ``texture``: a (skin ProjectedTexture, interior colours (N,3) uint8) pair as
    :func:`face_texture` returns (the editor passes the one it shows); else computed from
    ``photo`` (H,W,3) uint8.  Without either the mesh is untextured (plain colours)."""
    from faceedit.io.meshes import ExportMesh, MeshPart
    from faceedit.render.atlas import interior_triangles, skin_triangles

    weights = result.expression if expression is None else np.asarray(expression, np.float64).ravel()
    if texture is None and photo is not None:
        texture = face_texture(model, result, photo)
    skin = skin_triangles(model)
    tris = np.asarray(model.triangles, np.int64)
    if texture is not None:
        skin_tex, colors = texture
        parts = [MeshPart("skin", tris[skin], skin_tex.strip_uv(model.uv_coords), model.triangle_uvs[skin],
                          skin_tex.image)]
    else:
        colors = None
        parts = [MeshPart("skin", tris[skin])]
    if interior:
        parts.append(MeshPart("interior", tris[interior_triangles(model)], color=(235, 225, 215),
                              vertex_colors=None if colors is None else np.asarray(colors, np.uint8)))
    morph = expression_targets(model, result.identity, weights)
    vertices = model.vertices(result.identity, weights).astype(np.float64)
    return ExportMesh(vertices, parts, morph)


def write_mesh(path: str | Path, model, result: FitResult, photo: np.ndarray | None = None) -> list[Path]:
    """Write the fitted mesh (.obj, .ply or .glb by suffix) textured from ``photo`` (H,W,3) uint8
    (see :func:`fitted_mesh`); returns the files written."""
    from faceedit.io.meshes import save_mesh

    return save_mesh(path, fitted_mesh(model, result, photo))


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON atomically (``faceedit.io.atomic_write``)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "w") as f:
            json.dump(data, f, indent=1, allow_nan=False)
    except OSError as exc:
        raise FaceEditError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def overlay_layers(model, result: FitResult) -> dict[str, np.ndarray]:
    """What the fit overlay draws, in image px: ``targets`` (68,2) input landmarks, ``fitted``
    (68,2) projected fitted landmarks, ``hull`` (H,2) and ``contacts`` (17,2) of the last
    adaptive round (empty (0,2) otherwise), ``contour`` (17,2) the fitted contour."""
    last = next((r for r in reversed(result.rounds) if r.hull.shape[0]), None)
    empty = np.zeros((0, 2))
    return {
        "targets": result.target_landmarks,
        "fitted": result.landmarks_2d,
        "hull": last.hull if last is not None else empty,
        "contacts": last.contact_points if last is not None else empty,
        "contour": result.landmarks_2d[:17],
    }


def draw_overlay(rgb: np.ndarray, model, result: FitResult) -> np.ndarray:
    """The photo (H,W,3) uint8 with the input landmarks (green), the fitted landmarks (red), the
    hull (cyan, closed) and the contact points (yellow rings) joined to their targets
    -> a new (H,W,3) uint8 array.  Markers scale with the face (``overlay.marker_size``)."""
    from faceedit.render import overlay as ov

    lay = overlay_layers(model, result)
    canvas = np.array(rgb, dtype=np.uint8, copy=True)
    if canvas.ndim == 2:
        canvas = np.repeat(canvas[..., None], 3, axis=2)
    canvas = np.ascontiguousarray(canvas)
    size = ov.marker_size(ov.face_size(lay["targets"]))
    r, width = size.radius, size.line_width
    if lay["hull"].shape[0] >= 2:
        ov.draw_polyline(canvas, lay["hull"], (0, 220, 255), width, closed=True)
    n = lay["contacts"].shape[0]
    if n:
        ov.draw_segments(canvas, lay["targets"][:n], lay["contacts"], (255, 220, 0), width)
        ov.draw_points(canvas, lay["contacts"], (255, 220, 0), r, filled=False, thickness=width)
    ov.draw_points(canvas, lay["targets"], (0, 230, 0), r)
    ov.draw_points(canvas, lay["fitted"], (255, 40, 40), 0.8 * r)
    return canvas
