"""The native build's content-addressed cache (compiled objects, generated sources):
one per user, like ccache, shared by the build (:mod:`torus_fmu.native.make`) and the
derivative generator (:mod:`torus_fmu.native.exact_derivatives`)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir", "cached_object", "store_object"]

_OBJECTS: dict[str, bytes] = {}  # compiled objects of this process, by content hash


def cache_dir() -> Path | None:
    """A per-user object cache (like ccache): $TORUS_FMU_CACHE, else
    $XDG_CACHE_HOME/torus_fmu/objects or ~/.cache/torus_fmu/objects; None if unusable."""
    base = os.environ.get("TORUS_FMU_CACHE")
    if base is None:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        base = str(Path(xdg) / "torus_fmu" / "objects")
    try:
        path = Path(base)
        path.mkdir(parents=True, exist_ok=True)
        return path
    except OSError:
        return None


def cached_object(key: str) -> bytes | None:
    """The bytes stored under ``key`` (this process's, else the disk cache's), or None."""
    if key in _OBJECTS:
        return _OBJECTS[key]
    cache = cache_dir()
    if cache is not None and (cache / f"{key}.o").is_file():
        try:
            _OBJECTS[key] = (cache / f"{key}.o").read_bytes()
            return _OBJECTS[key]
        except OSError:
            return None
    return None


def store_object(key: str, data: bytes) -> None:
    """Keep ``data`` under ``key`` for this process and in the disk cache (if usable)."""
    _OBJECTS[key] = data
    cache = cache_dir()
    if cache is None:
        return
    try:  # write then rename: concurrent builds never see a partial object
        tmp = cache / f"{key}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, cache / f"{key}.o")
    except OSError:
        pass
