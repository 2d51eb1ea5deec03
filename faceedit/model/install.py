"""Installing the face model: read the ICT Face Model Light from a folder, .zip or
.tar.* (or download upstream's .zip first), validate it and write the compiled
model atomically to ``compiled_model_path()`` (or a given path).

The engine behind ``faceedit model install``; the GUI calls the same functions
with its own progress callback.
"""

from __future__ import annotations

import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from faceedit.errors import ModelError
from faceedit.model.face_model import FaceModel
from faceedit.model.ict import Progress, read_ict
from faceedit.model.store import save_model
from faceedit.paths import cache_dir, compiled_model_path

UPSTREAM_REPO = "https://github.com/ICT-VGL/ICT-FaceKit"
UPSTREAM_URL = UPSTREAM_REPO + "/archive/refs/heads/master.zip"
ARCHIVE_NAME = "ICT-FaceKit-master.zip"
_CHUNK = 1 << 20


def _manual_hint() -> str:
    return (
        f"Download it yourself from {UPSTREAM_REPO} (Code > Download ZIP, or `git clone`), "
        f"then install from the local file: `faceedit model install PATH/{ARCHIVE_NAME}` "
        "(a folder or a .tar.* of FaceXModel/ works too)."
    )


def download_upstream(
    url: str = UPSTREAM_URL,
    dest_dir: str | Path | None = None,
    progress: Progress | None = None,
    timeout: float = 60.0,
) -> Path:
    """Download the ICT-FaceKit .zip into ``dest_dir`` (default ``cache_dir()``) -> its path.

    A complete earlier download is reused.  The file is written as ``.part`` and
    renamed when complete.  ``progress(done, total, what)`` in bytes (``total`` 0
    when the server does not say).  Network and disk failures raise ModelError
    telling how to install from a local file instead.
    """
    import urllib.error
    import urllib.request
    from http.client import HTTPException

    dest_dir = Path(dest_dir) if dest_dir is not None else cache_dir()
    target = dest_dir / ARCHIVE_NAME
    if target.is_file() and zipfile.is_zipfile(target):
        return target
    part = target.with_name(target.name + ".part")
    try:
        dest_dir.mkdir(parents=True, exist_ok=True)
        request = urllib.request.Request(url, headers={"User-Agent": "faceedit-model-install"})
        with urllib.request.urlopen(request, timeout=timeout) as response, open(part, "wb") as out:
            total = int(response.headers.get("Content-Length") or 0)
            done = 0
            while chunk := response.read(_CHUNK):
                out.write(chunk)
                done += len(chunk)
                if progress:
                    progress(done, total, ARCHIVE_NAME)
        if total and done != total:
            raise ModelError(f"the download from {url} stopped after {done} of {total} bytes. " + _manual_hint())
        if not zipfile.is_zipfile(part):
            raise ModelError(f"what {url} sent is not a .zip archive. " + _manual_hint())
        os.replace(part, target)
    except ModelError:
        part.unlink(missing_ok=True)
        raise
    except (urllib.error.URLError, HTTPException, OSError, ValueError) as exc:
        part.unlink(missing_ok=True)
        reason = getattr(exc, "reason", None) or exc
        raise ModelError(f"could not download the ICT Face Model from {url} ({reason}). " + _manual_hint()) from exc
    except BaseException:  # Cancelled, KeyboardInterrupt: leave no partial file
        part.unlink(missing_ok=True)
        raise
    return target


@dataclass(frozen=True)
class InstallResult:
    """What ``install_model`` did: the compiled file written, the model, where it came from."""

    path: Path
    model: FaceModel
    source: Path
    seconds: float
    warnings: tuple[str, ...] = field(default=())


def install_model(
    source: str | Path | None = None,
    dest: str | Path | None = None,
    progress: Progress | None = None,
    download_progress: Progress | None = None,
    caches=None,
) -> InstallResult:
    """Read, validate and compile the ICT Face Model Light -> InstallResult.

    ``source``: a folder, .zip or .tar.* holding ``FaceXModel/``; None downloads the
    upstream .zip first (``download_upstream``).  ``dest``: the compiled file
    (default ``compiled_model_path()``), written atomically so a failed install
    leaves an earlier model intact.  ``progress`` reports reading the source,
    ``download_progress`` the download (both ``(done, total, what)`` in bytes).
    ``caches(model) -> (meta, arrays)``: start-up caches stored with it (the front ends pass
    ``faceedit.precompute.build_caches``).  Raises ModelError (with what to do) on any bad input.
    """
    from faceedit.model.facs import load_facs

    start = time.perf_counter()
    target = Path(dest).expanduser() if dest is not None else compiled_model_path()
    if target.is_dir():
        raise ModelError(f"{target} is a folder; give the path of the compiled model file (e.g. {target / 'ict-facekit.npz'})")
    downloaded = source is None
    src = download_upstream(progress=download_progress) if downloaded else Path(source).expanduser()
    try:
        model = read_ict(src, progress=progress)
    except ModelError as exc:
        if downloaded:  # do not keep reusing a bad download
            src.unlink(missing_ok=True)
            raise ModelError(f"{exc} (the downloaded {src.name} was removed; run the install again)") from exc
        raise
    warnings = tuple(load_facs().check(model.expression_names))
    try:
        save_model(model, target, caches=caches(model) if caches is not None else None)
    except OSError as exc:
        raise ModelError(f"cannot write the compiled model to {target}: {exc}") from exc
    return InstallResult(target, model, src, time.perf_counter() - start, warnings)
