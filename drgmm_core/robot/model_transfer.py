"""A model version on a computer that does not share the learner's filesystem (ROS-free).

The learner announces each version with the model file's bytes, its SHA-256 and its size
(:class:`~drgmm_core.robot.learner.UpdateResult`, the ``drgmm_interfaces/ModelUpdate`` message). A receiver
(:func:`place_model`) checks the bytes against the checksum and the size, then uses the announced path when it can
read a file there with that checksum (a shared filesystem), else writes the bytes atomically into its own cache
directory and uses that file. An announcement without a checksum (an older learner) names a path only, used
unchecked.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import DrgmmInputError
from ..model.fileio import atomic_write_bytes
from .learner import UpdateResult, file_sha256, sha256_hex

#: the file name of a received version in a cache directory (version, the first 16 hex digits of its sha256)
CACHE_PATTERN = re.compile(r"^model_v(\d+)_([0-9a-f]{16})\.npz$")
SHA256_PATTERN = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class PlacedModel:
    """Where a received version is to be loaded from: ``path``; ``source`` "path" (the announced file, its checksum
    verified, or unchecked when the announcement had none) or "message" (the announcement's bytes, written to the
    cache); ``checked`` whether a checksum was verified.

    Attributes
    ----------
    path : Path
        The file to load.
    source : {"path", "message"}
        Where it came from.
    checked : bool
        A checksum was verified.
    """

    path: Path
    source: str
    checked: bool


def check_announcement(update: UpdateResult) -> None:
    """The structural checks of an announcement: a path or bytes; a sha256 of 64 lowercase hex digits when given
    (required with bytes); bytes of the announced size. DrgmmInputError (one line) otherwise.

    Parameters
    ----------
    update : UpdateResult
        The announcement.
    """
    v = f"model v{update.version}"
    if not str(update.path or "") and not update.data:
        raise DrgmmInputError(f"{v}: the announcement has neither a path nor the model's bytes")
    if update.sha256 and not SHA256_PATTERN.match(update.sha256):
        raise DrgmmInputError(f"{v}: sha256 {update.sha256[:80]!r} is not 64 lowercase hex digits")
    if update.data:
        if not update.sha256:
            raise DrgmmInputError(f"{v}: the model's bytes come without a sha256")
        if len(update.data) != int(update.size):
            raise DrgmmInputError(f"{v}: {len(update.data)} bytes received, the announcement says {update.size}")


def cache_path(cache_dir: str | os.PathLike, version: int, sha256: str) -> Path:
    """The file of version ``version`` with checksum ``sha256`` in ``cache_dir``.

    Parameters
    ----------
    cache_dir : str or PathLike
        The cache folder.
    version : int
        Model version.
    sha256 : str
        The file's checksum (hex).

    Returns
    -------
    Path
    """
    return Path(cache_dir) / f"model_v{int(version)}_{sha256[:16]}.npz"


def place_model(update: UpdateResult, cache_dir: str | os.PathLike) -> PlacedModel:
    """Where to load an announced version from, after checking it (module docstring).

    Parameters
    ----------
    update : UpdateResult
        The announcement (version, path, sha256, size, data).
    cache_dir : path
        The receiver's own directory for received models (created when needed).

    Returns
    -------
    PlacedModel

    Raises
    ------
    DrgmmInputError
        The announcement fails :func:`check_announcement`; its bytes do not have its sha256; it has a sha256 but
        neither bytes nor a readable file with that checksum at its path.
    OSError
        The cache directory cannot be written.
    """
    check_announcement(update)
    v = f"model v{update.version}"
    if not update.sha256:  # an older learner: the path only, unchecked
        return PlacedModel(Path(update.path), "path", False)
    if update.data and sha256_hex(update.data) != update.sha256:
        raise DrgmmInputError(f"{v}: the received bytes do not have the announced sha256 {update.sha256[:16]}...")
    announced = Path(update.path) if str(update.path or "") else None
    if announced is not None and file_sha256(announced) == update.sha256:
        return PlacedModel(announced, "path", True)
    if not update.data:
        raise DrgmmInputError(f"{v}: {announced} is not readable here or is not the announced file (sha256 "
                              f"{update.sha256[:16]}...), and the announcement carries no model bytes")
    target = cache_path(cache_dir, update.version, update.sha256)
    if file_sha256(target) != update.sha256:
        atomic_write_bytes(target, update.data)
    return PlacedModel(target, "message", True)


def prune_cache(cache_dir: str | os.PathLike, keep: str | os.PathLike | None) -> list[Path]:
    """Remove the received models (files named as :func:`cache_path` names them) of ``cache_dir`` other than
    ``keep``; nothing else is touched. Returns the files removed (a file that cannot be removed is left).

    Parameters
    ----------
    cache_dir : str or PathLike
        The cache folder.
    keep : str or PathLike or None
        The file to keep.

    Returns
    -------
    list of Path
    """
    directory = Path(cache_dir)
    keep_path = Path(keep).resolve() if keep is not None else None
    removed = []
    try:
        entries = list(directory.iterdir())
    except OSError:
        return removed
    for f in entries:
        if CACHE_PATTERN.match(f.name) and f.resolve() != keep_path:
            try:
                f.unlink()
                removed.append(f)
            except OSError:
                pass
    return removed
