"""Drawing on RGB arrays with OpenCV: points, polylines, segments, boxes, text, and
the landmark overlay, and the marker size for a face (``marker_size``).  No Qt.

Canvases are ``(H, W, 3) uint8`` C-contiguous RGB arrays; colours are RGB triples
of 0-255 ints.  Coordinates are px with pixel centres at integers (the landmark
convention); drawing is sub-pixel (OpenCV ``shift``) and anti-aliased by default.
The ``draw_*`` functions draw **in place** and return the canvas; NaN points are
skipped (a NaN splits a polyline).  ``landmark_overlay`` returns a new array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from faceedit.landmarks import IBUG_CLOSED_GROUPS, IBUG_GROUPS

Color = tuple[int, int, int]

#: overlay colours of the iBUG groups (RGB); the contour (jaw, 0-16) has its own
GROUP_COLORS: dict[str, Color] = {
    "jaw": (255, 140, 0),
    "right_eyebrow": (255, 230, 40),
    "left_eyebrow": (255, 230, 40),
    "nose_bridge": (60, 200, 255),
    "nose_lower": (60, 200, 255),
    "right_eye": (40, 255, 120),
    "left_eye": (40, 255, 120),
    "outer_lips": (255, 60, 140),
    "inner_lips": (255, 60, 140),
}
BOX_COLOR: Color = (0, 170, 255)
OTHER_BOX_COLOR: Color = (170, 170, 170)

#: marker radius per px of face size (``face_size``), so markers cover the same share of any face
MARKER_RADIUS_PER_FACE = 1 / 100
#: the smallest marker radius drawn (px), so markers stay visible on small faces
MIN_MARKER_RADIUS = 1.0

_SHIFT = 4  # sub-pixel bits
_ONE = 1 << _SHIFT


@dataclass(frozen=True)
class MarkerSize:
    """How big to draw a face's markers: dot ``radius`` and ``line_width`` (px of the canvas
    drawn on: image px for overlays written to files, screen px in a zoomed view)."""

    radius: float
    line_width: int


def face_size(points: np.ndarray) -> float:
    """The size of a face in px: the longest side of the bounding box of its finite
    ``points`` ``(N, 2)`` px (for 68 landmarks: about the face width, brows to chin high);
    0.0 for fewer than two finite points."""
    p = _as_points(points)
    p = p[np.isfinite(p).all(axis=1)]
    return float(np.ptp(p, axis=0).max()) if len(p) > 1 else 0.0


def marker_size(face_px: float, zoom: float = 1.0, min_radius: float = MIN_MARKER_RADIUS,
                max_radius: float | None = None) -> MarkerSize:
    """Marker size for a face ``face_px`` image px large (``face_size``) shown at ``zoom``
    (canvas px per image px; 1 for an overlay drawn on the photo itself).

    ``radius = face_px * zoom * MARKER_RADIUS_PER_FACE`` clamped to ``[min_radius, max_radius]``
    (canvas px), ``line_width = max(1, round(radius / 2))``.  Every overlay uses it: the
    landmark overlay, ``faceedit fit --overlay``; the editor can call it with its view zoom
    (and a ``max_radius`` so close-ups do not get huge markers).
    """
    if not (math.isfinite(face_px) and face_px >= 0 and math.isfinite(zoom) and zoom > 0):
        raise ValueError(f"face size and zoom must be finite, size >= 0 and zoom > 0, got {face_px!r}, {zoom!r}")
    radius = max(float(min_radius), face_px * zoom * MARKER_RADIUS_PER_FACE)
    if max_radius is not None:
        radius = min(radius, float(max_radius))
    return MarkerSize(radius, max(1, round(radius / 2)))


def point_colors(n: int = 68) -> np.ndarray:
    """``(n, 3) uint8`` colour of each iBUG point (by group; grey beyond 68)."""
    out = np.full((n, 3), 200, np.uint8)
    for name, idx in IBUG_GROUPS.items():
        idx = [i for i in idx if i < n]
        out[idx] = GROUP_COLORS[name]
    return out


def draw_points(canvas: np.ndarray, points: np.ndarray, color=(255, 255, 0), radius: float = 2.0,
                filled: bool = True, thickness: int = 1, antialias: bool = True) -> np.ndarray:
    """Draw a dot of ``radius`` px at each of ``points`` ``(N, 2)`` px.

    ``color``: one RGB triple, or ``(N, 3)`` colours, one per point.  ``filled=False``
    draws rings of ``thickness`` px.
    """
    _check_canvas(canvas)
    pts = _as_points(points)
    colors = _colors(color, len(pts))
    r = max(0, round(radius * _ONE))
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    for (x, y), c in zip(pts, colors):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        cv2.circle(canvas, _fixed(x, y), r, c, -1 if filled else max(1, int(thickness)), line, _SHIFT)
    return canvas


def draw_polyline(canvas: np.ndarray, points: np.ndarray, color=(255, 255, 0), thickness: int = 1,
                  closed: bool = False, antialias: bool = True) -> np.ndarray:
    """Draw the polyline through ``points`` ``(N, 2)`` px (``closed``: back to the first)."""
    _check_canvas(canvas)
    pts = _as_points(points)
    ok = np.isfinite(pts).all(axis=1)
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    c = _colors(color, 1)[0]
    runs, start = [], None
    for i, good in enumerate(ok):
        if good and start is None:
            start = i
        if not good and start is not None:
            runs.append(pts[start:i])
            start = None
    if start is not None:
        runs.append(pts[start:])
    whole = len(runs) == 1 and len(runs[0]) == len(pts)
    for run in runs:
        if len(run) < 2:
            continue
        fixed = np.rint(run * _ONE).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [fixed], bool(closed and whole), c, max(1, int(thickness)), line, _SHIFT)
    return canvas


def draw_segments(canvas: np.ndarray, starts: np.ndarray, ends: np.ndarray, color=(255, 255, 0),
                  thickness: int = 1, antialias: bool = True) -> np.ndarray:
    """Draw a segment from each of ``starts`` ``(N, 2)`` to the matching ``ends`` ``(N, 2)`` px.

    ``color``: one RGB triple or ``(N, 3)``.  Segments with a NaN end are skipped.
    """
    _check_canvas(canvas)
    a, b = _as_points(starts), _as_points(ends)
    if a.shape != b.shape:
        raise ValueError(f"starts {a.shape} and ends {b.shape} differ in shape")
    colors = _colors(color, len(a))
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    for p, q, c in zip(a, b, colors):
        if np.isfinite(p).all() and np.isfinite(q).all():
            cv2.line(canvas, _fixed(*p), _fixed(*q), c, max(1, int(thickness)), line, _SHIFT)
    return canvas


def draw_box(canvas: np.ndarray, box, color: Color = BOX_COLOR, thickness: int = 1,
             label: str | None = None) -> np.ndarray:
    """Draw ``box`` ``(x0, y0, x1, y1)`` px (pixel edges, as face boxes), with an optional label above."""
    _check_canvas(canvas)
    x0, y0, x1, y1 = (float(v) for v in box)
    # edges -> the centres of the outermost pixels inside the box
    corners = np.array([[x0, y0], [x1 - 1, y0], [x1 - 1, y1 - 1], [x0, y1 - 1]])
    draw_polyline(canvas, corners, color, thickness, closed=True, antialias=False)
    if label:
        draw_text(canvas, label, (x0, y0 - 4 - thickness), color)
    return canvas


def draw_text(canvas: np.ndarray, text: str, origin, color: Color = (255, 255, 255),
              scale: float | None = None, thickness: int | None = None) -> np.ndarray:
    """Write ``text`` with its baseline starting at ``origin`` ``(x, y)`` px, on a dark
    outline so it reads on any photo.  ``scale`` defaults to the image size."""
    _check_canvas(canvas)
    if scale is None:
        scale = max(0.4, max(canvas.shape[:2]) / 1600)
    if thickness is None:
        thickness = max(1, round(scale * 1.5))
    org = (int(round(origin[0])), int(round(max(origin[1], 12 * scale))))
    c = _colors(color, 1)[0]
    for dx, dy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):  # dark outline: same glyphs, offset
        cv2.putText(canvas, text, (org[0] + dx, org[1] + dy), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0),
                    thickness, cv2.LINE_AA)
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, c, thickness, cv2.LINE_AA)
    return canvas


def landmark_overlay(rgb: np.ndarray, landmarks: np.ndarray, box=None, other_boxes=(),
                     lines: bool = True, numbers: bool = False, radius: float | None = None,
                     label: str | None = None, other_landmarks=()) -> np.ndarray:
    """A copy of ``rgb`` ``(H, W, 3) uint8`` with the 68 ``landmarks`` ``(68, 2)`` px drawn:
    points coloured by iBUG group (contour 0-16 in its own colour), the group
    polylines when ``lines``, point numbers when ``numbers``, the chosen face ``box``
    (with ``label``) and ``other_boxes`` (other faces found) in grey; ``other_landmarks``
    (a sequence of ``(68, 2)``: other faces' points) are drawn too.

    ``radius`` defaults to ``marker_size(face_size(points))`` for each face.
    """
    canvas = np.array(rgb, dtype=np.uint8, copy=True, order="C")
    _check_canvas(canvas)
    faces = [_as_points(p) for p in (landmarks, *other_landmarks)]
    for pts in faces:
        if len(pts) != 68:
            raise ValueError(f"expected 68 landmarks, got {len(pts)}")
    main = marker_size(face_size(faces[0])) if radius is None else MarkerSize(radius, max(1, round(radius / 2)))
    for other in other_boxes:
        draw_box(canvas, other, OTHER_BOX_COLOR, main.line_width)
    if box is not None:
        draw_box(canvas, box, BOX_COLOR, main.line_width, label)
    for k, pts in enumerate(faces):
        size = main if k == 0 or radius is not None else marker_size(face_size(pts))
        _draw_face(canvas, pts, size, lines, numbers)
    return canvas


def _draw_face(canvas: np.ndarray, pts: np.ndarray, size: MarkerSize, lines: bool, numbers: bool) -> None:
    if lines:
        for name, idx in IBUG_GROUPS.items():
            draw_polyline(canvas, pts[list(idx)], GROUP_COLORS[name], max(1, size.line_width // 2),
                          closed=name in IBUG_CLOSED_GROUPS)
    draw_points(canvas, pts, point_colors(68), size.radius)
    if numbers:
        r = size.radius
        scale = max(0.3, r / 5)
        for i, (x, y) in enumerate(pts):
            if math.isfinite(x) and math.isfinite(y):
                draw_text(canvas, str(i), (x + r + 1, y - r - 1), (255, 255, 255), scale, 1)


# --------------------------------------------------------------------------- helpers


def _check_canvas(canvas) -> None:
    if not isinstance(canvas, np.ndarray) or canvas.dtype != np.uint8 or canvas.ndim != 3 \
            or canvas.shape[2] != 3:
        shape = getattr(canvas, "shape", None)
        raise ValueError(f"the canvas must be a (H, W, 3) uint8 array, got {shape} "
                         f"{getattr(canvas, 'dtype', type(canvas).__name__)}")
    if not canvas.flags.c_contiguous or not canvas.flags.writeable:
        raise ValueError("the canvas must be a writeable C-contiguous array (use np.ascontiguousarray)")


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, np.float64)
    if p.ndim == 1 and p.shape[0] == 2:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be an (N, 2) array, got shape {p.shape}")
    return p


def _colors(color, n: int) -> list[tuple[int, int, int]]:
    c = np.asarray(color)
    if c.shape == (3,):
        return [tuple(int(v) for v in c)] * n
    if c.shape == (n, 3):
        return [tuple(int(v) for v in row) for row in c]
    raise ValueError(f"a colour is an RGB triple or one per point ({n}, 3), got shape {c.shape}")


def _fixed(x: float, y: float) -> tuple[int, int]:
    return int(round(x * _ONE)), int(round(y * _ONE))
