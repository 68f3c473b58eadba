"""A transform tree (ROS-free): the frames of ``/tf`` and ``/tf_static`` and the transform between any two of them
at a time, with the rules of tf2's buffer (``tf2::BufferCore``, ROS 2 Jazzy) that a node relies on.

* Each frame has at most one parent at a time; a transform gives the pose of ``child`` in ``parent`` (it maps child
  coordinates to parent coordinates), as ``geometry_msgs/TransformStamped`` does.
* A *static* transform holds at every time. A frame's first transform makes it static or dynamic for good (tf2
  allocates a frame's cache once): a later static one goes into a dynamic frame's cache at its stamp, a later
  dynamic one replaces a static frame's transform. A dynamic one is kept for ``cache_time`` seconds (default 10, tf2's)
  behind the newest of its frame; between two stamps it is interpolated (translation linearly, rotation by slerp),
  at a stamp it is exact, outside the stamps it kept it is an :class:`ExtrapolationError` (one stamp: only that
  stamp).
* Time 0 asks for the latest common time: the oldest of the newest stamps of the dynamic links on the path (static
  links do not count; all static: any time).
* Refused on insertion, as tf2 does (:class:`TransformError`, the tf2 code in the message): a frame its own
  parent, an empty frame name, NaN, a quaternion whose squared norm is off 1 by 0.01 or more (a nearer one is
  normalised). A leading ``/`` is dropped on insertion; in a lookup it is an :class:`InvalidFrameError`. Data older
  than ``cache_time`` behind a frame's newest, or at a stamp the frame already has, is ignored (``set_transform``
  returns False; tf2's TF_OLD_DATA and TF_REPEATED_DATA warnings).
* A lookup between frames the tree has never seen is an :class:`UnknownFrameError`; between frames of two trees, a
  :class:`ConnectivityError`.

Times are integer nanoseconds (a ROS stamp's ``sec * 10**9 + nanosec``): a lookup at a stamp finds that stamp exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DrgmmInputError

#: seconds a dynamic transform is kept behind its frame's newest (tf2's default cache time)
CACHE_TIME = 10.0
#: tolerance on a quaternion's squared norm (tf2's)
QUATERNION_TOLERANCE = 1e-2
#: longest parent chain walked before the tree is declared to hold a loop (tf2's)
MAX_DEPTH = 1000


class TransformError(DrgmmInputError):
    """A transform that cannot be stored or looked up (one line saying why)."""


class InvalidFrameError(TransformError):
    """An empty frame name, or one that starts with ``/``, in a lookup (tf2's InvalidArgumentException)."""


class UnknownFrameError(TransformError):
    """A frame no transform has named (tf2's LookupException)."""


class ConnectivityError(TransformError):
    """Two frames of different trees (tf2's ConnectivityException)."""


class ExtrapolationError(TransformError):
    """A time outside what a dynamic transform's cache holds (tf2's ExtrapolationException)."""


# ============================================================================ rigid transforms
#: the pose of a camera's optical frame (z forward, x right, y down) in its body frame (x forward, y left, z up): the
#: fixed rotation between the two frames of REP 103 (roll -pi/2, yaw -pi/2; quaternion (-0.5, 0.5, -0.5, 0.5))
OPTICAL_IN_BODY = np.array([[0.0, 0.0, 1.0, 0.0],
                            [-1.0, 0.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, 1.0]])


def matrix_from_tq(translation, quaternion) -> np.ndarray:
    """The 4 x 4 homogeneous matrix of a translation (3,) and a unit quaternion (x, y, z, w).

    Parameters
    ----------
    translation : (3,) array_like
        Translation.
    quaternion : (4,) array_like
        Unit quaternion (x, y, z, w).

    Returns
    -------
    (4, 4) array
    """
    x, y, z, w = (float(v) for v in quaternion)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = np.asarray(translation, float).reshape(3)
    return T


def tq_from_matrix(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(translation (3,), unit quaternion (x, y, z, w) with w >= 0) of a rigid 4 x 4 matrix.

    Parameters
    ----------
    T : (4, 4) array
        A rigid transform.

    Returns
    -------
    translation : (3,) array
    quaternion : (4,) array
    """
    from scipy.spatial.transform import Rotation

    T = np.asarray(T, float)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return T[:3, 3].copy(), (-q if q[3] < 0 else q)


def inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid 4 x 4 matrix.

    Parameters
    ----------
    T : (4, 4) array
        A rigid transform.

    Returns
    -------
    (4, 4) array
    """
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, ratio: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (x, y, z, w), along the shorter arc.

    Parameters
    ----------
    q0, q1 : (4,) array
        Unit quaternions (x, y, z, w).
    ratio : float
        0 gives q0, 1 gives q1.

    Returns
    -------
    (4,) array
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 1 - 1e-12:
        q = q0 + ratio * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = np.arccos(min(dot, 1.0))
    return (np.sin((1 - ratio) * angle) * q0 + np.sin(ratio * angle) * q1) / np.sin(angle)


# ============================================================================ the caches
@dataclass(frozen=True)
class _Sample:
    stamp: int  # ns
    parent: str
    translation: np.ndarray
    quaternion: np.ndarray

    def matrix(self) -> np.ndarray:
        return matrix_from_tq(self.translation, self.quaternion)


def _seconds(ns: int) -> str:
    return f"{ns * 1e-9:.6f}"


class _StaticCache:
    """One transform, valid at every time."""

    static = True

    def __init__(self) -> None:
        self.sample: _Sample | None = None

    def insert(self, sample: _Sample) -> bool:
        self.sample = sample
        return True

    def latest(self) -> tuple[int, str]:
        """(0: no time, parent)."""
        return 0, self.sample.parent

    def get(self, time: int) -> _Sample:
        return self.sample


class _TimeCache:
    """A frame's dynamic transforms, newest first, ``cache_ns`` deep."""

    static = False

    def __init__(self, cache_ns: int) -> None:
        self.cache_ns = int(cache_ns)
        self.samples: list[_Sample] = []  # newest first

    def insert(self, sample: _Sample) -> bool:
        """Keep ``sample``; False (ignored) when it is older than the cache keeps behind the newest, or at a stamp
        already held (tf2's TF_OLD_DATA, TF_REPEATED_DATA). Then drop what is ``cache_ns`` behind the newest."""
        if self.samples and sample.stamp + self.cache_ns < self.samples[0].stamp:
            return False
        i = 0
        while i < len(self.samples) and self.samples[i].stamp > sample.stamp:
            i += 1
        if i < len(self.samples) and self.samples[i].stamp == sample.stamp:
            return False
        self.samples.insert(i, sample)
        newest = self.samples[0].stamp
        while self.samples[-1].stamp + self.cache_ns < newest:
            self.samples.pop()
        return True

    def latest(self) -> tuple[int, str]:
        return self.samples[0].stamp, self.samples[0].parent

    def get(self, time: int) -> _Sample:
        """The transform at ``time`` (0: the newest); ExtrapolationError outside the kept stamps."""
        s = self.samples
        if time == 0:
            return s[0]
        if len(s) == 1:
            if s[0].stamp == time:
                return s[0]
            raise ExtrapolationError(f"Lookup would require extrapolation at time {_seconds(time)}, but only time "
                                     f"{_seconds(s[0].stamp)} is in the buffer")
        newest, oldest = s[0], s[-1]
        if time == newest.stamp:
            return newest
        if time == oldest.stamp:
            return oldest
        if time > newest.stamp:
            raise ExtrapolationError(f"Lookup would require extrapolation into the future. Requested time "
                                     f"{_seconds(time)} but the latest data is at time {_seconds(newest.stamp)}")
        if time < oldest.stamp:
            raise ExtrapolationError(f"Lookup would require extrapolation into the past. Requested time "
                                     f"{_seconds(time)} but the earliest data is at time {_seconds(oldest.stamp)}")
        k = next(i for i, x in enumerate(s) if x.stamp <= time)
        older, newer = s[k], s[k - 1]
        if older.parent != newer.parent:
            return older
        ratio = (time - older.stamp) / (newer.stamp - older.stamp)
        return _Sample(time, older.parent, older.translation + ratio * (newer.translation - older.translation),
                       slerp(older.quaternion, newer.quaternion, ratio))


# ============================================================================ the tree
class TransformTree:
    """The frames of ``/tf`` and ``/tf_static`` (module docstring).

    Parameters
    ----------
    cache_time : float
        Seconds a dynamic transform is kept behind its frame's newest.
    """

    def __init__(self, cache_time: float = CACHE_TIME) -> None:
        self.cache_ns = int(round(float(cache_time) * 1e9))
        self._caches: dict[str, _StaticCache | _TimeCache] = {}  # by child frame
        self._known: set[str] = set()  # every frame named as a child or a parent

    def set_transform(self, parent: str, child: str, translation, quaternion, stamp: int,
                      static: bool = False) -> bool:
        """Store the pose of ``child`` in ``parent`` at ``stamp`` (ns); ``static``: at every time.

        Parameters
        ----------
        parent, child : str
            Frame ids.
        translation : (3,) array_like
            Position of ``child`` in ``parent``.
        quaternion : (4,) array_like
            Its orientation (x, y, z, w).
        stamp : int
            Time (ns).
        static : bool
            Valid at every time.

        Returns
        -------
        bool
            False when the data is ignored, as tf2 ignores it: older than the frame's cache keeps (TF_OLD_DATA) or
            at a stamp the frame already has (TF_REPEATED_DATA).

        Raises
        ------
        TransformError
            A frame its own parent, an empty name, NaN, a quaternion that is not a unit one (tf2's code first).
        """
        parent, child = str(parent).removeprefix("/"), str(child).removeprefix("/")
        t = np.asarray(translation, float).reshape(3)
        q = np.asarray(quaternion, float).reshape(4)
        if child == parent:
            raise TransformError(f"TF_SELF_TRANSFORM: frame_id and child_frame_id are both {child!r}")
        if not child:
            raise TransformError("TF_NO_CHILD_FRAME_ID: the transform has no child_frame_id")
        if not parent:
            raise TransformError(f"TF_NO_FRAME_ID: the transform of {child!r} has no frame_id")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise TransformError(f"TF_NAN_INPUT: the transform of {child!r} is not finite")
        if abs(float(q @ q) - 1.0) >= QUATERNION_TOLERANCE:
            raise TransformError(f"TF_DENORMALIZED_QUATERNION: the rotation of {child!r} is not a unit quaternion "
                                 f"({', '.join(f'{v:g}' for v in q)})")
        cache = self._caches.get(child)
        if cache is None:  # a frame's kind is set by its first transform, as tf2 allocates a frame's cache once
            cache = self._caches[child] = _StaticCache() if static else _TimeCache(self.cache_ns)
        self._known.update((parent, child))
        return cache.insert(_Sample(int(stamp), parent, t, q / np.linalg.norm(q)))

    def frames(self) -> list[str]:
        """Every frame the tree knows, sorted.

        Returns
        -------
        list of str
        """
        return sorted(self._known)

    def parent(self, frame: str) -> str | None:
        """The latest parent of ``frame`` (None: a root or unknown).

        Parameters
        ----------
        frame : str
            A frame id.

        Returns
        -------
        str or None
        """
        cache = self._caches.get(frame)
        return None if cache is None else cache.latest()[1]

    # ------------------------------------------------------------------ lookups
    def _check(self, frame: str, what: str) -> None:
        if not frame:
            raise InvalidFrameError(f"the {what} frame is empty (in tf2 frame_ids cannot be empty)")
        if frame.startswith("/"):
            raise InvalidFrameError(f"the {what} frame {frame!r} starts with a '/' (in tf2 frame_ids cannot)")
        if frame not in self._known:
            raise UnknownFrameError(f"frame {frame!r} ({what}) does not exist (known frames: "
                                    f"{', '.join(self.frames()) or 'none'})")

    def _up(self, frame: str, time: int | None) -> tuple[list[tuple[str, np.ndarray]], TransformError | None]:
        """The chain from ``frame`` to its root at ``time`` (None: each link's latest): [(ancestor, pose of
        ``frame`` in it)], and the error that stopped the walk before the root (None: it reached the root)."""
        chain = [(frame, np.eye(4))]
        f, T = frame, np.eye(4)
        for _ in range(MAX_DEPTH):
            cache = self._caches.get(f)
            if cache is None:
                return chain, None
            try:
                sample = cache.get(0 if time is None else time)
            except ExtrapolationError as exc:
                return chain, exc
            T = sample.matrix() @ T
            f = sample.parent
            chain.append((f, T))
        raise TransformError(f"the tf tree is invalid: it contains a loop through {frame!r}")

    def _link_times(self, frame: str, stop: str) -> list[int]:
        """The latest stamps of the dynamic links from ``frame`` up to ``stop``."""
        out, f = [], frame
        for _ in range(MAX_DEPTH):
            if f == stop:
                return out
            cache = self._caches[f]
            stamp, f = cache.latest()
            if not cache.static:
                out.append(stamp)
        raise TransformError(f"the tf tree is invalid: it contains a loop through {frame!r}")

    def _common(self, target: str, source: str, time: int | None) -> tuple[str | None, list, list, list]:
        src, src_err = self._up(source, time)
        tgt, tgt_err = self._up(target, time)
        in_src = dict(src)
        for f, _T in tgt:
            if f in in_src:
                return f, src, tgt, []
        return None, src, tgt, [e for e in (src_err, tgt_err) if e is not None]

    def latest_common_time(self, target: str, source: str) -> int:
        """The latest time (ns) at which ``source`` can be expressed in ``target``: the oldest of the newest stamps of
        the dynamic links between them; 0 when every link is static (any time).

        Parameters
        ----------
        target, source : str
            Frame ids.

        Returns
        -------
        int
            Time (ns).
        """
        self._check(target, "target")
        self._check(source, "source")
        if target == source:
            cache = self._caches.get(source)
            return 0 if cache is None or cache.static else cache.latest()[0]
        common, *_ = self._common(target, source, None)
        if common is None:
            raise self._not_connected(target, source)
        times = self._link_times(source, common) + self._link_times(target, common)
        return min(times) if times else 0

    def _not_connected(self, target: str, source: str) -> ConnectivityError:
        return ConnectivityError(f"could not find a connection between {target!r} and {source!r}: they are not "
                                 "part of the same tree")

    def lookup(self, target: str, source: str, time: int = 0) -> np.ndarray:
        """The pose (4 x 4) of ``source`` in ``target`` at ``time`` (ns; 0: the latest common time): it maps
        ``source`` coordinates to ``target`` coordinates, as tf2's ``lookup_transform(target, source, time)``.

        Parameters
        ----------
        target, source : str
            Frame ids.
        time : int
            Time (ns); 0: the latest common time.

        Returns
        -------
        (4, 4) array

        Raises
        ------
        InvalidFrameError, UnknownFrameError, ConnectivityError, ExtrapolationError
        """
        self._check(target, "target")
        self._check(source, "source")
        if target == source:
            return np.eye(4)
        if time == 0:
            time = self.latest_common_time(target, source)
        common, src, tgt, errors = self._common(target, source, int(time))
        if common is None:
            if errors:
                raise type(errors[0])(f"{errors[0]}, when looking up the transform from {source!r} to {target!r}")
            raise self._not_connected(target, source)
        return inverse(dict(tgt)[common]) @ dict(src)[common]

    def can_transform(self, target: str, source: str, time: int = 0) -> tuple[bool, str]:
        """(whether :meth:`lookup` would succeed, why not: "" when it would).

        Parameters
        ----------
        target, source : str
            Frame ids.
        time : int
            Time (ns); 0: the latest common time.

        Returns
        -------
        ok : bool
        why : str
        """
        try:
            self.lookup(target, source, time)
        except TransformError as exc:
            return False, str(exc)
        return True, ""
