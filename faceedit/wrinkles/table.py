"""The expression-wrinkle table (Hong et al. 2020, Sec. 2.2.1): one SQLite file, one row per
(person, expression, region) with the patch, the same person's neutral patch, the feature
vector, where the photo came from and the curator's fields.

No Qt.  Every write is one transaction (``with self._conn``), so a crash leaves the file as it
was before the write or after it, never between.  The schema is versioned (``meta`` table,
``SCHEMA_VERSION``); docs/FILE_FORMATS.md describes it.  A file that is not such a table, is
damaged or comes from a newer FaceEdit gives :class:`TableError` naming the file.

Patches are stored as PNG (RGB); features as little-endian float32 bytes.
"""

from __future__ import annotations

import datetime as _dt
import sqlite3
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError, one_line

SCHEMA_VERSION = 1
FORMAT = "faceedit-wrinkle-table"
#: the paper's eight expression names: the vocabulary of the ``expression`` column (extensible)
EXPRESSIONS = ("neutral", "angry", "surprised", "smiling", "disgusted", "frowning", "sad", "screaming")
#: fields a curator may change with :meth:`WrinkleTable.update`
EDITABLE = ("included", "flag", "tag", "note", "expression")


class TableError(FaceEditError):
    """A wrinkle table cannot be opened, read or written (missing, damaged, not a table, newer schema)."""


@dataclass
class WrinkleRow:
    """One row of the table (without its images and features; see :meth:`WrinkleTable.patch`)."""

    id: int
    person: str
    expression: str
    region: str
    source_path: str
    source_sha256: str
    added_at: str
    included: bool
    flag: str
    tag: str
    note: str


@dataclass
class RowSnapshot:
    """Everything a row holds (its columns incl. patch, neutral patch and feature bytes): what
    :meth:`WrinkleTable.delete` returns and :meth:`WrinkleTable.restore` puts back."""

    values: dict = field(default_factory=dict)


@dataclass
class SourcePhoto:
    """A photo the table was built from: ``sha256`` of its bytes, ``path``, ``person``,
    ``expression``, ``fit`` (FitResult.to_dict() as JSON text), ``added_at``."""

    sha256: str
    path: str
    person: str
    expression: str
    fit: str
    added_at: str


_ROW_COLUMNS = ("id", "person", "expression", "region", "source_path", "source_sha256", "added_at",
                "included", "flag", "tag", "note")
_ALL_COLUMNS = _ROW_COLUMNS + ("neutral_sha256", "patch", "neutral_patch", "features")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sources (
    sha256 TEXT PRIMARY KEY, path TEXT NOT NULL, person TEXT NOT NULL, expression TEXT NOT NULL,
    fit TEXT NOT NULL, added_at TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS rows (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    person TEXT NOT NULL, expression TEXT NOT NULL, region TEXT NOT NULL,
    source_path TEXT NOT NULL, source_sha256 TEXT NOT NULL, neutral_sha256 TEXT NOT NULL,
    added_at TEXT NOT NULL,
    included INTEGER NOT NULL DEFAULT 1, flag TEXT NOT NULL DEFAULT '', tag TEXT NOT NULL DEFAULT '',
    note TEXT NOT NULL DEFAULT '',
    patch BLOB NOT NULL, neutral_patch BLOB NOT NULL, features BLOB NOT NULL);
CREATE INDEX IF NOT EXISTS rows_region_expression ON rows (region, expression);
CREATE INDEX IF NOT EXISTS rows_person ON rows (person);
"""


def now_iso() -> str:
    """The current time, ISO-8601 UTC to the second (``2026-12-16T17:20:00Z``)."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def encode_png(rgb: np.ndarray) -> bytes:
    """(h,w,3) uint8 RGB -> PNG bytes."""
    import cv2

    a = np.ascontiguousarray(np.asarray(rgb, np.uint8))
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"a patch must be (h, w, 3) uint8, got {a.shape}")
    ok, buf = cv2.imencode(".png", a[:, :, ::-1])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes, where: str) -> np.ndarray:
    """PNG bytes -> (h,w,3) uint8 RGB; TableError (``where`` names the file and row) if damaged."""
    import cv2

    img = None
    if isinstance(data, (bytes, bytearray, memoryview)) and len(data):
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise TableError(f"{where}: the stored patch image is damaged")
    return np.ascontiguousarray(img[:, :, ::-1])


class WrinkleTable:
    """One wrinkle table file.  Open with :meth:`open` (``create=True`` makes a new one)."""

    def __init__(self, path: Path, conn: sqlite3.Connection):
        self.path = Path(path)
        self._conn = conn
        self._lock = threading.RLock()  # one connection, usable from any thread (the editor's workers)

    # -- opening -----------------------------------------------------------------------------
    @classmethod
    def open(cls, path, create: bool = False) -> WrinkleTable:
        path = Path(path).expanduser()
        if path.is_dir():
            raise TableError(f"{path}: is a folder, not a wrinkle table file")
        if not path.exists() and not create:
            raise TableError(f"{path}: no such wrinkle table (build one with `faceedit wrinkles build`)")
        if path.exists() and not path.is_file():
            raise TableError(f"{path}: not a regular file, so not a wrinkle table")
        fresh = not path.exists() or path.stat().st_size == 0
        if fresh and not create:
            raise TableError(f"{path}: an empty file, not a wrinkle table")
        if fresh and not path.parent.is_dir():
            raise TableError(f"{path}: the folder {path.parent} does not exist")
        try:
            conn = sqlite3.connect(str(path), timeout=30.0, isolation_level="DEFERRED", check_same_thread=False)
        except sqlite3.Error as exc:
            raise TableError(f"{path}: cannot be opened as a wrinkle table ({one_line(exc)})") from None
        table = cls(path, conn)
        try:
            table._check_or_create(fresh)
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise TableError(f"{path}: not a wrinkle table or damaged ({one_line(exc)})") from None
        except TableError:
            conn.close()
            raise
        return table

    def _check_or_create(self, fresh: bool) -> None:
        c = self._conn
        names = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if fresh or not names:
            with c:
                c.executescript(_SCHEMA)
                c.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                              [("format", FORMAT), ("schema_version", str(SCHEMA_VERSION)), ("created_at", now_iso())])
            return
        if "meta" not in names:
            raise TableError(f"{self.path}: an SQLite file, but not a FaceEdit wrinkle table (no meta table)")
        meta = dict(c.execute("SELECT key, value FROM meta").fetchall())
        if meta.get("format") != FORMAT:
            raise TableError(f"{self.path}: an SQLite file, but not a FaceEdit wrinkle table "
                             f"(format {meta.get('format')!r})")
        try:
            version = int(meta.get("schema_version", ""))
        except ValueError:
            raise TableError(f"{self.path}: damaged wrinkle table (schema version {meta.get('schema_version')!r})") from None
        if version > SCHEMA_VERSION:
            raise TableError(f"{self.path}: made by a newer FaceEdit (table schema {version}, this one reads up to "
                             f"{SCHEMA_VERSION}): update FaceEdit")
        missing = {"sources", "rows"} - names
        if missing:
            raise TableError(f"{self.path}: damaged wrinkle table (missing {', '.join(sorted(missing))})")
        cols = {r[1] for r in c.execute("PRAGMA table_info(rows)")}
        if not set(_ALL_COLUMNS) <= cols:
            raise TableError(f"{self.path}: damaged wrinkle table (rows lacks "
                             f"{', '.join(sorted(set(_ALL_COLUMNS) - cols))})")
        res = c.execute("PRAGMA quick_check").fetchone()
        if not res or res[0] != "ok":
            raise TableError(f"{self.path}: damaged wrinkle table (SQLite check: {one_line(res[0] if res else '?')})")

    def close(self) -> None:
        if self._conn is not None:
            with self._lock:
                self._conn.close()
                self._conn = None

    def __enter__(self) -> WrinkleTable:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _q(self, sql: str, args=()) -> list:
        if self._conn is None:
            raise TableError(f"{self.path}: the table is closed")
        try:
            with self._lock:
                return self._conn.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise TableError(f"{self.path}: cannot read the wrinkle table ({one_line(exc)})") from None

    def _write(self, fn):
        if self._conn is None:
            raise TableError(f"{self.path}: the table is closed")
        try:
            with self._lock, self._conn:
                return fn(self._conn)
        except sqlite3.DatabaseError as exc:
            raise TableError(f"{self.path}: cannot write the wrinkle table ({one_line(exc)})") from None

    # -- reading -----------------------------------------------------------------------------
    @staticmethod
    def _where(region=None, expression=None, included=None, person=None) -> tuple[str, list]:
        parts, args = [], []
        for col, val in (("region", region), ("expression", expression), ("person", person)):
            if val is not None:
                parts.append(f"{col} = ?")
                args.append(str(val))
        if included is not None:
            parts.append("included = ?")
            args.append(1 if included else 0)
        return (" WHERE " + " AND ".join(parts)) if parts else "", args

    @staticmethod
    def _row(r) -> WrinkleRow:
        d = dict(zip(_ROW_COLUMNS, r))
        d["included"] = bool(d["included"])
        return WrinkleRow(**d)

    def rows(self, region=None, expression=None, included=None, person=None) -> list[WrinkleRow]:
        """The rows matching every given filter, by id."""
        w, a = self._where(region, expression, included, person)
        return [self._row(r) for r in self._q(f"SELECT {', '.join(_ROW_COLUMNS)} FROM rows{w} ORDER BY id", a)]

    def count(self, region=None, expression=None, included=None, person=None) -> int:
        w, a = self._where(region, expression, included, person)
        return int(self._q(f"SELECT COUNT(*) FROM rows{w}", a)[0][0])

    def row(self, id: int) -> WrinkleRow:
        r = self._q(f"SELECT {', '.join(_ROW_COLUMNS)} FROM rows WHERE id = ?", (int(id),))
        if not r:
            raise TableError(f"{self.path}: no row {id}")
        return self._row(r[0])

    def _blob(self, id: int, column: str) -> bytes:
        r = self._q(f"SELECT {column} FROM rows WHERE id = ?", (int(id),))
        if not r:
            raise TableError(f"{self.path}: no row {id}")
        return r[0][0]

    def patch(self, id: int) -> np.ndarray:
        """(h,w,3) uint8 RGB: the row's patch (the region cut from the photo's UV texture)."""
        return decode_png(self._blob(id, "patch"), f"{self.path} row {id}")

    def neutral_patch(self, id: int) -> np.ndarray:
        """(h,w,3) uint8 RGB: the same region of the same person's neutral photo."""
        return decode_png(self._blob(id, "neutral_patch"), f"{self.path} row {id}")

    def thumbnail(self, id: int, size: int = 64) -> np.ndarray:
        """(size,size,3) uint8: the patch scaled to fit a square, centred on black."""
        import cv2

        p = self.patch(id)
        h, w = p.shape[:2]
        s = size / max(h, w)
        nw, nh = max(1, round(w * s)), max(1, round(h * s))
        small = cv2.resize(p, (nw, nh), interpolation=cv2.INTER_AREA)
        out = np.zeros((size, size, 3), np.uint8)
        y0, x0 = (size - nh) // 2, (size - nw) // 2
        out[y0:y0 + nh, x0:x0 + nw] = small
        return out

    def feature(self, id: int) -> np.ndarray:
        """(D,) float32: the row's feature vector."""
        b = self._blob(id, "features")
        if not isinstance(b, bytes) or len(b) % 4:
            raise TableError(f"{self.path} row {id}: the stored feature vector is damaged")
        return np.frombuffer(b, "<f4").copy()

    def features(self, region: str, expression: str, included_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The feature vectors of one region and expression -> (ids (n,) int64, F (n,D) float32)."""
        w, a = self._where(region, expression, True if included_only else None)
        rs = self._q(f"SELECT id, features FROM rows{w} ORDER BY id", a)
        if not rs:
            return np.zeros(0, np.int64), np.zeros((0, 0), np.float32)
        if not all(isinstance(r[1], bytes) for r in rs):
            raise TableError(f"{self.path}: damaged wrinkle table (feature vectors of {region}/{expression} "
                             "are not stored as bytes)")
        ids = np.array([r[0] for r in rs], np.int64)
        dims = {len(r[1]) for r in rs}
        if len(dims) != 1 or next(iter(dims)) % 4:
            raise TableError(f"{self.path}: damaged wrinkle table (feature vectors of {region}/{expression} "
                             "differ in length)")
        F = np.frombuffer(b"".join(r[1] for r in rs), "<f4").reshape(len(rs), -1).astype(np.float32)
        return ids, F

    def expressions(self) -> list[str]:
        return [r[0] for r in self._q("SELECT DISTINCT expression FROM rows ORDER BY expression")]

    def persons(self) -> list[str]:
        return [r[0] for r in self._q("SELECT DISTINCT person FROM rows ORDER BY person")]

    def regions(self) -> list[str]:
        return [r[0] for r in self._q("SELECT DISTINCT region FROM rows ORDER BY region")]

    def has_source(self, sha256: str) -> bool:
        """Whether a photo with these bytes was already added (its rows may since be deleted)."""
        return bool(self._q("SELECT 1 FROM sources WHERE sha256 = ?", (str(sha256),)))

    def source(self, sha256: str) -> SourcePhoto:
        r = self._q("SELECT sha256, path, person, expression, fit, added_at FROM sources WHERE sha256 = ?", (sha256,))
        if not r:
            raise TableError(f"{self.path}: no source photo {sha256[:12]}")
        return SourcePhoto(*r[0])

    def sources(self) -> list[SourcePhoto]:
        return [SourcePhoto(*r) for r in self._q(
            "SELECT sha256, path, person, expression, fit, added_at FROM sources ORDER BY person, expression, path")]

    def meta(self) -> dict:
        return dict(self._q("SELECT key, value FROM meta"))

    # -- writing -----------------------------------------------------------------------------
    def add_photo(self, source: SourcePhoto, regions: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                  neutral_sha256: str | None = None) -> list[int]:
        """Add one photo: its ``source`` record and one row per region ``{region: (patch (h,w,3)
        uint8, neutral patch (h,w,3) uint8, features (D,) float32)}``, all in one transaction.
        -> the new row ids.  A photo already in the table: TableError."""
        prepared = [(name, encode_png(p), encode_png(n), np.asarray(f, "<f4").tobytes())
                    for name, (p, n, f) in regions.items()]
        nsha = neutral_sha256 or source.sha256

        def go(c):
            if c.execute("SELECT 1 FROM sources WHERE sha256 = ?", (source.sha256,)).fetchone():
                raise TableError(f"{self.path}: the photo {source.path} is already in the table")
            c.execute("INSERT INTO sources VALUES (?, ?, ?, ?, ?, ?)",
                      (source.sha256, source.path, source.person, source.expression, source.fit, source.added_at))
            ids = []
            for name, p, n, f in prepared:
                cur = c.execute(
                    "INSERT INTO rows (person, expression, region, source_path, source_sha256, neutral_sha256, "
                    "added_at, included, flag, tag, note, patch, neutral_patch, features) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, 1, '', '', '', ?, ?, ?)",
                    (source.person, source.expression, name, source.path, source.sha256, nsha, source.added_at,
                     p, n, f))
                ids.append(int(cur.lastrowid))
            return ids

        return self._write(go)

    def update(self, id: int, **fields) -> dict:
        """Change a row's curator fields (``included``, ``flag``, ``tag``, ``note``, ``expression``)
        -> their old values (pass them back to undo)."""
        bad = set(fields) - set(EDITABLE)
        if bad:
            raise TableError(f"{self.path}: cannot change {', '.join(sorted(bad))} (editable: {', '.join(EDITABLE)})")
        if not fields:
            return {}
        if "expression" in fields and not str(fields["expression"]).strip():
            raise TableError(f"{self.path}: an expression name cannot be empty")
        names = list(fields)

        def go(c):
            old = c.execute(f"SELECT {', '.join(names)} FROM rows WHERE id = ?", (int(id),)).fetchone()
            if old is None:
                raise TableError(f"{self.path}: no row {id}")
            vals = [(1 if fields[k] else 0) if k == "included" else str(fields[k]) for k in names]
            c.execute(f"UPDATE rows SET {', '.join(k + ' = ?' for k in names)} WHERE id = ?", (*vals, int(id)))
            return {k: (bool(v) if k == "included" else v) for k, v in zip(names, old)}

        return self._write(go)

    def delete(self, id: int) -> RowSnapshot:
        """Remove a row -> its :class:`RowSnapshot` (for :meth:`restore`)."""

        def go(c):
            r = c.execute(f"SELECT {', '.join(_ALL_COLUMNS)} FROM rows WHERE id = ?", (int(id),)).fetchone()
            if r is None:
                raise TableError(f"{self.path}: no row {id}")
            c.execute("DELETE FROM rows WHERE id = ?", (int(id),))
            return RowSnapshot(dict(zip(_ALL_COLUMNS, r)))

        return self._write(go)

    def restore(self, snapshot: RowSnapshot) -> int:
        """Put a deleted row back (same id and content) -> its id."""
        v = snapshot.values

        def go(c):
            c.execute(f"INSERT INTO rows ({', '.join(_ALL_COLUMNS)}) VALUES ({', '.join('?' * len(_ALL_COLUMNS))})",
                      [v[k] for k in _ALL_COLUMNS])
            return int(v["id"])

        return self._write(go)


__all__ = ["EDITABLE", "EXPRESSIONS", "FORMAT", "SCHEMA_VERSION", "RowSnapshot", "SourcePhoto", "TableError",
           "WrinkleRow", "WrinkleTable", "decode_png", "encode_png", "now_iso"]
