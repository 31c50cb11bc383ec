"""Derived blobs: results computed from stored blobs, kept under a key made of their inputs.

A content-addressed blob is named by the SHA-256 of its bytes, so it can only be found
once it exists. A derived result (a body's inertia, say) must be found before it is
computed, so it is named by the SHA-256 of what determines it:

    key = sha256(kind \\0 part_1 \\0 ... \\0 part_n)

(the source blob's key, the parameters, the version of the code that computes it).
Derived blobs live in their own folder, `<blob root>/derived/<source key>/<derived key>`,
so every key of the content-addressed folder still hashes to its bytes, and erasing a
source (a body's mesh) erases what was derived from it (`erase`); deleting one only
costs a recomputation.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from bodyatlas.store.blobs import FolderBlobStore, check_key


def derived_key(kind: str, *parts: object) -> str:
    """SHA-256 hex digest of the kind and the parts, NUL-separated (no part can run into the next)."""
    return hashlib.sha256("\0".join([kind, *map(str, parts)]).encode()).hexdigest()


class DerivedBlobs:
    def __init__(self, blobs: FolderBlobStore):
        self.root = blobs.root / "derived"

    def path(self, source: str, key: str) -> Path:
        return self.root / check_key(source) / check_key(key)

    def get(self, source: str, key: str) -> bytes | None:
        """The bytes derived from blob `source` under `key`, or None when nothing is stored yet."""
        try:
            return self.path(source, key).read_bytes()
        except FileNotFoundError:
            return None

    def erase(self, source: str) -> None:
        """Everything derived from blob `source` (its owner erased it)."""
        shutil.rmtree(self.root / check_key(source), ignore_errors=True)

    def put(self, source: str, key: str, data: bytes) -> None:
        """Store atomically: two requests computing the same result at once both leave a whole file."""
        dest = self.path(source, key)
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=".derived-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, dest)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
