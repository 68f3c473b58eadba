"""Safe ``.npz`` files: atomic writes (temp file + fsync + rename) and reads with one-line errors, no pickle."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelFormatError

META_KEY = "__metadata__"


def atomic_write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
    """Write arrays and a JSON metadata entry to ``path`` atomically: readers see the old file or the new one,
    never a partial one, even if the process is killed mid-write.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    arrays : dict of str to array
        Plain arrays (no object dtype).
    metadata : dict
        JSON-serialisable metadata.
    """
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    for k, v in payload.items():
        if v.dtype == object:
            raise TypeError(f"array {k!r} has dtype object; model files hold plain arrays only")
    payload[META_KEY] = np.array(json.dumps(metadata, sort_keys=True))
    _atomic_write(Path(path), lambda fh: np.savez(fh, **payload))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, as :func:`atomic_write_npz` writes a model file.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    text : str
        Its content.
    """
    data = text.encode("utf-8")
    _atomic_write(Path(path), lambda fh: fh.write(data))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, as :func:`atomic_write_npz` writes a model file.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    data : bytes
        Its content.
    """
    _atomic_write(Path(path), lambda fh: fh.write(data))


def _atomic_write(path: Path, write: Any) -> None:
    """``write(binary file)`` into a temporary file beside ``path``, fsync, rename over ``path``, fsync the
    directory."""
    directory = path.parent if str(path.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            # mkstemp creates the file 0600; give it the mode a plain open() would (the old file's, or by umask)
            os.fchmod(fh.fileno(), _target_mode(path))
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def _target_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0o022)
        os.umask(mask)
        return 0o666 & ~mask


def read_npz(path: str | os.PathLike, what: str = "file") -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read every array of an ``.npz`` (allow_pickle=False) and its JSON metadata (empty if absent).

    Parameters
    ----------
    path : str or PathLike
        The ``.npz`` file.
    what : str
        What the file is, for the error messages.

    Returns
    -------
    arrays : dict of str to array
    metadata : dict
    """
    path = Path(path)
    if not path.exists():
        raise ModelFormatError(f"{what} {path}: no such file")
    if path.is_dir():
        raise ModelFormatError(f"{what} {path}: is a directory")
    # np.load falls back to unpickling for anything that is neither .npz nor .npy, so random bytes would be
    # reported as "pickled objects": check the zip signature first.
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise ModelFormatError(f"{what} {path}: cannot be read ({exc})") from None
    if head not in (b"PK\x03\x04", b"PK\x05\x06"):
        problem = "empty file" if not head else "not an .npz archive"
        raise ModelFormatError(f"{what} {path}: truncated or corrupt ({problem})")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError) as exc:
        raise ModelFormatError(f"{what} {path}: truncated or corrupt ({exc})") from None
    except ValueError as exc:
        msg = str(exc)
        if "pickle" in msg.lower():
            raise ModelFormatError(f"{what} {path}: contains pickled objects, refused") from None
        raise ModelFormatError(f"{what} {path}: not a readable .npz ({msg.splitlines()[0]})") from None
    except (OSError, zipfile.LargeZipFile) as exc:
        raise ModelFormatError(f"{what} {path}: cannot be read ({exc})") from None
    except Exception as exc:  # zlib errors and the like inside a damaged archive
        raise ModelFormatError(f"{what} {path}: truncated or corrupt ({type(exc).__name__}: {exc})") from None
    meta: dict[str, Any] = {}
    if META_KEY in arrays:
        raw = arrays.pop(META_KEY)
        try:
            meta = json.loads(str(raw[()]))
        except (ValueError, TypeError) as exc:
            raise ModelFormatError(f"{what} {path}: corrupt metadata ({exc})") from None
        if not isinstance(meta, dict):
            raise ModelFormatError(f"{what} {path}: corrupt metadata (not an object)")
    return arrays, meta
