"""Atomic output: files and folders that appear whole or not at all, and JSON summaries."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

__all__ = ["atomic_path", "atomic_dir", "to_jsonable", "write_json", "MANIFEST"]


# ---------------------------------------------------------------------- atomic output
_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs follow the umask
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


#: The list of files an output folder received from hexfem, kept inside that folder.
MANIFEST = ".hexfem-output.json"


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary directory beside ``path``; on success its files replace ``path``'s.

    The folder is written whole: files that an earlier hexfem output put into ``path`` (listed
    in its :data:`MANIFEST`) and that the new output does not write again are removed, so no
    stale file of an earlier run survives beside the new ones; files hexfem did not write are
    kept. On failure ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield tmp
        path.mkdir(parents=True, exist_ok=True)
        names = sorted(item.name for item in tmp.iterdir())
        for stale in set(_manifest(path)) - set(names):
            target = path / stale
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            elif target.exists() or target.is_symlink():
                target.unlink()
        for name in names:
            target = path / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(tmp / name, target)
        with atomic_path(path / MANIFEST) as m:
            m.write_text(json.dumps({"files": names}, indent=1) + "\n")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _manifest(path: Path) -> list[str]:
    """Names listed in ``path``'s manifest (none when it has none or it cannot be read)."""
    try:
        names = json.loads((path / MANIFEST).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    # only plain names inside the folder: a manifest never reaches outside it
    return [n for n in names if isinstance(n, str) and n and Path(n).name == n and n not in (".", "..")]


# ---------------------------------------------------------------------- JSON
def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) into plain JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_jsonable(data), indent=1) + "\n")
