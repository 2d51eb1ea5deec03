"""File digests: one streaming hash for every place that fingerprints a file."""

from __future__ import annotations

import hashlib
from pathlib import Path


def file_digest(path: str | Path, algorithm: str = "sha256") -> str:
    """Hex digest of the file at ``path`` (read in 1 MiB blocks); ``algorithm`` any
    :mod:`hashlib` name.  Raises OSError when the file cannot be read."""
    h = hashlib.new(algorithm)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
