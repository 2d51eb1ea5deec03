"""dlib's 68-point shape predictor read once into numpy arrays, and run with numpy.

Loading ``shape_predictor_68_face_landmarks.dat`` with dlib takes ~0.75 s of every start on this
machine (a 100 MB file of variable-length integers, parsed while holding the GIL), longer than
everything else a command-line fit does.  The model itself is small and regular: an ensemble of
regression trees (Kazemi & Sullivan 2014), ``C`` cascade levels of ``T`` trees of depth ``D``,
each leaf a (2*68,) shape update.  :func:`convert` reads the .dat once (dlib's serialization
format, decoded here) into arrays kept in FaceEdit's cache folder; :func:`load` maps them back
in milliseconds; :class:`TreePredictor` runs the cascade exactly as dlib's
``shape_predictor::operator()`` does (same similarity transform, same float32 arithmetic and
summation order, same rounding of pixel positions and of the output points), so its points are
dlib's (tests/test_tree_predictor.py compares them on real photos).

Arrays (``c`` cascade level, ``t`` tree, ``s`` split node 0..2^D-2 in dlib's order, ``l`` leaf,
``f`` feature pixel; shapes in dlib's normalized box coordinates, (0, 0)-(1, 1) = the box):

- ``initial_shape`` (136,) float32: x0, y0, x1, y1, ...;
- ``split_idx`` (C, T, S, 2) int32: the two feature pixels a split compares; ``split_thresh``
  (C, T, S) float32: go to child 2s+1 when ``pix[i1] - pix[i2] > thresh``, else 2s+2;
- ``leaves`` (C, T, L, 136) float32 (memory-mapped; ~65 MB);
- ``anchor_idx`` (C, F) int32 (the landmark each feature pixel hangs from) and ``deltas``
  (C, F, 2) float32 (its offset in the initial shape's frame).

No Qt, no dlib import (the conversion reads the file itself).
"""

from __future__ import annotations

import json
import os
from array import array
from pathlib import Path

import numpy as np

#: bump when the stored arrays change meaning
FORMAT_VERSION = 1
N_POINTS = 68


class PredictorFileError(ValueError):
    """The .dat file is not a dlib shape predictor this module can read."""


# --------------------------------------------------------------------------- dlib's format
def _token_starts(data: bytes) -> np.ndarray:
    """Start offsets of every integer in dlib's serialization (each: a control byte, low 4 bits =
    how many little-endian bytes follow, bit 7 = negative; a float is two of them, mantissa and
    exponent).  The whole predictor file is such integers back to back."""
    step = bytes(((c & 0x0F) + 1) for c in range(256))
    starts = array("l")
    append = starts.append
    pos, end = 0, len(data)
    while pos < end:
        append(pos)
        pos += step[data[pos]]
    if pos != end:
        raise PredictorFileError("the file ends inside a number")
    return np.frombuffer(starts, dtype=np.int64 if starts.itemsize == 8 else np.int32).astype(np.int64)


def _decode(data: bytes, starts: np.ndarray) -> np.ndarray:
    """The integers at ``starts`` -> (n,) int64."""
    buf = np.frombuffer(data, np.uint8)
    out = np.empty(len(starts), np.int64)
    for a in range(0, len(starts), 1 << 22):
        s = starts[a:a + (1 << 22)]
        ctrl = buf[s]
        n = (ctrl & 0x0F).astype(np.int64)
        if (n > 8).any():
            raise PredictorFileError("a number longer than 8 bytes")
        val = np.zeros(len(s), np.int64)
        for k in range(8):
            has = n > k
            if not has.any():
                break
            byte = np.zeros(len(s), np.int64)
            byte[has] = buf[s[has] + 1 + k]
            val |= byte << (8 * k)
        out[a:a + len(s)] = np.where(ctrl & 0x80, -val, val)
    return out


class _Reader:
    """Walks the decoded integer stream with dlib's structure."""

    def __init__(self, ints: np.ndarray) -> None:
        self.v = ints
        self.i = 0

    def int(self) -> int:
        if self.i >= len(self.v):
            raise PredictorFileError("the file ends early")
        x = int(self.v[self.i])
        self.i += 1
        return x

    def floats(self, n: int) -> np.ndarray:
        """``n`` dlib floats (mantissa, exponent pairs) -> float32 (exactly: they came from float32)."""
        pairs = self.v[self.i:self.i + 2 * n]
        if len(pairs) != 2 * n:
            raise PredictorFileError("the file ends early")
        self.i += 2 * n
        m, e = pairs[0::2], pairs[1::2]
        if (np.abs(e) > 1000).any():  # dlib's codes for inf / nan
            raise PredictorFileError("infinite or undefined numbers in the model")
        return np.ldexp(m.astype(np.float64), e.astype(np.int32)).astype(np.float32)

    def column(self) -> np.ndarray:
        """A dlib ``matrix<float,0,1>`` (rows, cols written negated by newer dlib)."""
        nr, nc = abs(self.int()), abs(self.int())
        if nc != 1:
            raise PredictorFileError(f"expected a column vector, got {nr}x{nc}")
        return self.floats(nr)


def read_dat(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Parse dlib's ``shape_predictor`` file -> the arrays of the module docstring (~4 s for the
    68-point model, pure Python for the offsets; run once by :func:`convert`)."""
    data = Path(path).read_bytes()
    if data[:2] != b"\x01\x01":  # the integer 1, dlib's shape_predictor format version
        raise PredictorFileError("not a dlib shape predictor of version 1")
    try:
        return _read(data)
    except (IndexError, ValueError) as exc:
        if isinstance(exc, PredictorFileError):
            raise
        raise PredictorFileError(f"not a dlib shape predictor ({exc})") from None


def _read(data: bytes) -> dict[str, np.ndarray]:
    r = _Reader(_decode(data, _token_starts(data)))
    r.int()  # the version
    initial = r.column()
    n_levels = r.int()
    n_trees = None
    idx, thresh, leaves = [], [], []
    for _ in range(n_levels):
        nt = r.int()
        if n_trees is None:
            n_trees = nt
        if nt != n_trees:
            raise PredictorFileError("cascade levels with different numbers of trees")
        for _ in range(nt):
            ns = r.int()
            block = r.v[r.i:r.i + 4 * ns].reshape(ns, 4)
            r.i += 4 * ns
            idx.append(block[:, :2].astype(np.int32))
            thresh.append(np.ldexp(block[:, 2].astype(np.float64), block[:, 3].astype(np.int32)).astype(np.float32))
            nl = r.int()
            if nl != ns + 1:
                raise PredictorFileError("a tree whose leaves do not match its splits")
            leaves.append(np.stack([r.column() for _ in range(nl)]))
    n_anchor_lists = r.int()
    anchors = []
    for _ in range(n_anchor_lists):
        n = r.int()
        anchors.append(np.array([r.int() for _ in range(n)], np.int32))
    n_delta_lists = r.int()
    deltas = []
    for _ in range(n_delta_lists):
        n = r.int()
        deltas.append(r.floats(2 * n).reshape(n, 2))
    if r.i != len(r.v):
        raise PredictorFileError("unexpected data after the model")
    c, t = n_levels, n_trees
    out = {
        "initial_shape": initial,
        "split_idx": np.stack(idx).reshape(c, t, -1, 2),
        "split_thresh": np.stack(thresh).reshape(c, t, -1),
        "leaves": np.stack(leaves).reshape(c, t, -1, len(initial)),
        "anchor_idx": np.stack(anchors),
        "deltas": np.stack(deltas),
    }
    if len(anchors) != c or len(deltas) != c or len(initial) != 2 * N_POINTS:
        raise PredictorFileError("the cascade's parts do not match")
    n_feat = out["anchor_idx"].shape[1]
    if out["split_idx"].min() < 0 or out["split_idx"].max() >= n_feat or out["anchor_idx"].max() >= N_POINTS:
        raise PredictorFileError("indices outside the model")
    return out


# --------------------------------------------------------------------------- the cache
def _stamp(dat: Path) -> dict:
    st = dat.stat()
    return {"format": FORMAT_VERSION, "source": str(dat.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def cache_paths(dat: str | os.PathLike) -> tuple[Path, Path]:
    """Where the converted ``dat`` lives: ``(arrays.npz, leaves.npy)`` in FaceEdit's cache folder,
    named after the .dat and its resolved path, so two installs on one machine (two virtual
    environments, each with its own copy of the .dat) each keep their own cache: with one name
    for both, each start of the one found the other's cache stale, loaded dlib's model (~0.5 s
    holding the GIL) and re-converted it in the background (~7-13 s of the other core)."""
    import hashlib

    from faceedit.paths import cache_dir

    dat = Path(dat)
    where = hashlib.sha1(str(dat.resolve()).encode("utf-8", "surrogateescape")).hexdigest()[:10]
    name = f"{dat.stem}-{where}"
    folder = cache_dir() / "landmark-models"
    return folder / f"{name}.npz", folder / f"{name}.leaves.npy"


def convert(dat: str | os.PathLike) -> Path:
    """Read ``dat`` (:func:`read_dat`) and store its arrays in the cache (atomic writes; the leaves
    last, so a half-written cache is never taken for a whole one) -> the .npz path."""
    import io

    from faceedit.io.atomic import atomic_write

    dat = Path(dat)
    arrays = read_dat(dat)
    small, big = cache_paths(dat)
    small.parent.mkdir(parents=True, exist_ok=True)
    leaves = arrays.pop("leaves")
    with atomic_write(big, "wb") as f:
        np.save(f, np.ascontiguousarray(leaves))
    meta = dict(_stamp(dat), leaves_shape=list(leaves.shape))
    buf = io.BytesIO()
    np.savez(buf, meta=np.array(json.dumps(meta)), **arrays)
    with atomic_write(small, "wb") as f:
        f.write(buf.getvalue())
    prune_caches(dat)
    return small


def _cache_source(npz: Path) -> str | None:
    """The .dat path a converted cache was made from (its meta), None when it cannot be read."""
    try:
        with np.load(npz, allow_pickle=False) as z:
            return str(json.loads(str(z["meta"])).get("source") or "") or None
    except (OSError, ValueError, KeyError):
        return None


def prune_caches(dat: str | os.PathLike) -> list[Path]:
    """Remove the converted caches of ``dat``'s model that no install uses any more (called after each
    conversion): the unhashed name that versions before the per-install caches wrote, and those whose
    source .dat is gone (a deleted virtual environment or clone: ~66 MB each) or that cannot be read;
    never one being converted (its ``.converting`` lock is there) -> the files removed."""
    small, _ = cache_paths(dat)
    folder, stem = small.parent, Path(dat).stem
    removed: list[Path] = []
    for npz in [folder / f"{stem}.npz", *sorted(folder.glob(f"{stem}-*.npz"))]:
        if npz == small or not npz.exists() or npz.with_suffix(".converting").exists():
            continue
        if npz.name != f"{stem}.npz":
            source = _cache_source(npz)
            if source is not None and Path(source).exists():
                continue  # another install's own cache
        for f in (npz, npz.with_name(npz.name[: -len(".npz")] + ".leaves.npy")):
            try:
                f.unlink()
                removed.append(f)
            except FileNotFoundError:
                pass
    return removed


def load(dat: str | os.PathLike) -> TreePredictor | None:
    """The converted predictor of ``dat`` when the cache holds a current one, else None (never
    converted, the .dat changed, a damaged or partial cache, or ``FACEEDIT_NO_PREDICTOR_CACHE``
    set in the environment)."""
    if os.environ.get("FACEEDIT_NO_PREDICTOR_CACHE"):  # dlib's own loader (benchmarks, tests)
        return None
    dat = Path(dat)
    small, big = cache_paths(dat)
    try:
        with np.load(small, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
        if {k: meta.get(k) for k in ("format", "source", "size", "mtime_ns")} != _stamp(dat):
            return None
        leaves = np.load(big, mmap_mode="r", allow_pickle=False)
        if list(leaves.shape) != meta.get("leaves_shape") or leaves.dtype != np.float32:
            return None
        return TreePredictor(leaves=leaves, **arrays)
    except (OSError, ValueError, KeyError, TypeError, EOFError):
        return None


# --------------------------------------------------------------------------- running it
def _similarity(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 2x2 part of the least-squares similarity ``src`` -> ``dst`` ((N,2) each; Umeyama, as
    dlib's ``find_similarity_transform``), float64."""
    src = src.astype(np.float64)
    dst = dst.astype(np.float64)
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    sigma = (a * a).sum() / len(src)
    cov = (b.T @ a) / len(src)
    u, d, vt = np.linalg.svd(cov)
    s = np.ones(2)
    det = np.linalg.det(cov)
    if det < 0 or (det == 0 and np.linalg.det(u) * np.linalg.det(vt) < 0):
        s[1 if d[1] < d[0] else 0] = -1.0
    r = (u * s) @ vt
    c = (d * s).sum() / sigma if sigma != 0 else 1.0
    return c * r


def _intensity(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """dlib's ``get_pixel_intensity`` at pixels ``(x, y)`` -> float32: grey as is, RGB the integer
    mean of the channels."""
    if img.ndim == 2:
        return img[y, x].astype(np.float32)
    return (img[y, x].astype(np.uint16).sum(1) // 3).astype(np.float32)


class TreePredictor:
    """``predictor(img, (left, top, right, bottom)) -> (68, 2) int64`` px, like
    ``dlib.shape_predictor(img, dlib.rectangle(...))``'s parts: ``img`` (H, W, 3) or (H, W) uint8,
    the box in dlib's inclusive pixel corners."""

    def __init__(self, initial_shape, split_idx, split_thresh, leaves, anchor_idx, deltas) -> None:
        self.initial_shape = np.asarray(initial_shape, np.float32)
        self.split_idx = np.asarray(split_idx, np.int64)
        self.split_thresh = np.asarray(split_thresh, np.float32)
        c, t, n_leaf, n = leaves.shape
        self.leaves = leaves.view(np.ndarray).reshape(c * t * n_leaf, n)  # (no memmap subclass overhead)
        self._leaf_base = (np.arange(c)[:, None] * t + np.arange(t)) * n_leaf  # (C, T) first row of each tree
        self.anchor_idx = np.asarray(anchor_idx, np.int64)
        self.deltas = np.asarray(deltas, np.float32)
        self.depth = int(np.log2(self.split_idx.shape[2] + 1))
        self._initial_pts = self.initial_shape.reshape(-1, 2)
        self._trees = np.arange(self.split_idx.shape[1])

    @property
    def num_parts(self) -> int:
        return len(self.initial_shape) // 2

    def __call__(self, img: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        left, top, right, bottom = (float(v) for v in box)
        img = np.asarray(img)
        h, w = img.shape[:2]
        # dlib's unnormalizing_tform: (0,0) -> top-left, (1,0) -> top-right, (1,1) -> bottom-right
        scale = np.array([right - left, bottom - top])
        origin = np.array([left, top])
        shape = self.initial_shape.copy()
        trees = self._trees
        n_split = self.split_idx.shape[2]
        for c in range(len(self.split_idx)):
            pts = shape.reshape(-1, 2)
            m = _similarity(self._initial_pts, pts).astype(np.float32)
            d = self.deltas[c]
            # float32, as dlib: tform * delta + location(current_shape, anchor)
            q = np.empty_like(d)
            q[:, 0] = m[0, 0] * d[:, 0] + m[0, 1] * d[:, 1]
            q[:, 1] = m[1, 0] * d[:, 0] + m[1, 1] * d[:, 1]
            q += pts[self.anchor_idx[c]]
            p = np.floor(q.astype(np.float64) * scale + origin + 0.5).astype(np.int64)
            inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
            pix = np.zeros(len(p), np.float32)
            pix[inside] = _intensity(img, p[inside, 0], p[inside, 1])
            node = np.zeros(len(trees), np.int64)
            idx, th = self.split_idx[c], self.split_thresh[c]
            for _ in range(self.depth):
                i12 = idx[trees, node]
                go_left = (pix[i12[:, 0]] - pix[i12[:, 1]]) > th[trees, node]
                node = np.where(go_left, 2 * node + 1, 2 * node + 2)
            update = self.leaves[self._leaf_base[c] + node - n_split]
            # dlib adds the trees one after another in float32: reduce over axis 0 does the same
            shape = np.add.reduce(np.concatenate([shape[None], update]), axis=0)
        pts = shape.reshape(-1, 2).astype(np.float64)
        return np.floor(pts * scale + origin + 0.5).astype(np.int64)


# --------------------------------------------------------------------------- background build
#: a conversion started this long ago (s) without finishing is taken as dead
CONVERT_TIMEOUT_S = 600.0


def convert_in_background(dat: str | os.PathLike) -> bool:
    """Start :func:`convert` of ``dat`` in a separate process (at most one at a time: a lock file
    beside the cache) so the next start finds the cache; never raises.  True when started."""
    import subprocess
    import sys
    import time

    if os.environ.get("FACEEDIT_NO_PREDICTOR_CACHE"):
        return False
    small, _ = cache_paths(dat)
    lock = small.with_suffix(".converting")
    try:
        small.parent.mkdir(parents=True, exist_ok=True)
        try:
            if time.time() - lock.stat().st_mtime < CONVERT_TIMEOUT_S:
                return False
            lock.unlink()
        except FileNotFoundError:
            pass
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        os.close(fd)
        subprocess.Popen([sys.executable, "-m", "faceedit.landmarks.tree_predictor", str(dat), str(lock)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
        return True
    except OSError:
        return False


def _main(argv: list[str]) -> int:
    """``python -m faceedit.landmarks.tree_predictor DAT [LOCK]``: convert, then remove LOCK."""
    try:
        convert(argv[0])
        return 0
    except (OSError, PredictorFileError):
        return 1
    finally:
        if len(argv) > 1:
            Path(argv[1]).unlink(missing_ok=True)


if __name__ == "__main__":
    import sys

    raise SystemExit(_main(sys.argv[1:]))
