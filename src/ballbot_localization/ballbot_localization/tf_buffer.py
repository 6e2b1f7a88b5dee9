"""A transform buffer for ``/tf`` and ``/tf_static`` (ROS-free; what tf2's buffer does).

Each child frame has one parent and a time series of parent <- child transforms
(``set``; static ones hold at every time). ``lookup(target, source, stamp_ns)`` gives
the transform of points of ``source`` into ``target`` at that time, through the frames'
common ancestor: each hop interpolated between the samples around the stamp (linear
translation, slerp rotation). A stamp outside a hop's samples by more than
``max_extrapolation_ns`` raises ``ExtrapolationError``; unknown or unconnected frames
raise ``LookupError`` (both ``TransformError``). ``stamp_ns=None`` takes the newest
sample of every hop.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from ballbot_dynamics.transforms import Transform

__all__ = ["TransformError", "ExtrapolationError", "ConnectivityError", "TransformBuffer"]


class TransformError(Exception):
    """A lookup cannot be answered."""


class ExtrapolationError(TransformError):
    """The stamp lies outside the buffered samples of a hop."""


class ConnectivityError(TransformError):
    """A frame is unknown, or the two frames are not in one tree."""


@dataclass
class _Series:
    parent: str
    static: bool
    stamps: list = field(default_factory=list)
    transforms: list = field(default_factory=list)


class TransformBuffer:
    def __init__(self, cache_s: float = 10.0):
        self.cache_ns = int(cache_s * 1e9)
        self._series: dict[str, _Series] = {}

    # ------------------------------------------------------------------ input
    def set(self, parent: str, child: str, stamp_ns: int, transform: Transform,
            static: bool = False) -> None:
        """Record parent <- child at ``stamp_ns``; a new parent replaces the history."""
        if not parent or not child or parent == child:
            raise ValueError(f"transform needs two different frame names, got {parent!r} -> {child!r}")
        s = self._series.get(child)
        if s is None or s.parent != parent or s.static != static:
            s = self._series[child] = _Series(parent, static)
        if static:
            s.stamps, s.transforms = [stamp_ns], [transform]
            return
        if s.stamps and stamp_ns < s.stamps[0] - self.cache_ns:
            s.stamps.clear()                 # time went back (a restarted simulation)
            s.transforms.clear()
        i = bisect.bisect_left(s.stamps, stamp_ns)
        if i < len(s.stamps) and s.stamps[i] == stamp_ns:
            s.transforms[i] = transform
        else:
            s.stamps.insert(i, stamp_ns)
            s.transforms.insert(i, transform)
        cut = bisect.bisect_left(s.stamps, s.stamps[-1] - self.cache_ns)
        if cut:
            del s.stamps[:cut], s.transforms[:cut]

    def set_message(self, msg, static: bool = False) -> list[str]:
        """Record every transform of a tf2_msgs/TFMessage (or any object with its
        fields); returns why any was refused (not finite, a frame name missing)."""
        errors = []
        for t in msg.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            try:
                self.set(t.header.frame_id.lstrip("/"), t.child_frame_id.lstrip("/"),
                         int(t.header.stamp.sec) * 1_000_000_000 + int(t.header.stamp.nanosec),
                         Transform((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)), static)
            except ValueError as exc:
                errors.append(str(exc))
        return errors

    def clear(self) -> None:
        self._series.clear()

    # ------------------------------------------------------------------ queries
    def frames(self) -> dict[str, str]:
        """child -> parent of every frame with a transform."""
        return {child: s.parent for child, s in self._series.items()}

    def is_static(self, child: str) -> bool:
        return self._series[child].static

    def latest_stamp(self, child: str) -> int | None:
        s = self._series.get(child)
        return None if s is None or s.static or not s.stamps else s.stamps[-1]

    def path_to_root(self, frame: str) -> list[str]:
        """``frame``, its parent, ..., the root."""
        path, seen = [frame], {frame}
        while path[-1] in self._series:
            parent = self._series[path[-1]].parent
            if parent in seen:
                raise ConnectivityError(f"the frames form a cycle through {parent!r}")
            path.append(parent)
            seen.add(parent)
        return path

    def _hop(self, child: str, stamp_ns: int | None, max_extrapolation_ns: int) -> Transform:
        s = self._series[child]
        if s.static or stamp_ns is None:
            return s.transforms[-1]
        i = bisect.bisect_left(s.stamps, stamp_ns)
        if i < len(s.stamps) and s.stamps[i] == stamp_ns:
            return s.transforms[i]
        if i == 0 or i == len(s.stamps):
            edge = 0 if i == 0 else -1
            if abs(s.stamps[edge] - stamp_ns) > max_extrapolation_ns:
                raise ExtrapolationError(
                    f"{s.parent} -> {child}: no transform at {stamp_ns * 1e-9:.3f} s "
                    f"(buffered {s.stamps[0] * 1e-9:.3f} .. {s.stamps[-1] * 1e-9:.3f} s)")
            return s.transforms[edge]
        t0, t1 = s.stamps[i - 1], s.stamps[i]
        return s.transforms[i - 1].interpolate(s.transforms[i], (stamp_ns - t0) / (t1 - t0))

    def lookup(self, target: str, source: str, stamp_ns: int | None = None,
               max_extrapolation_ns: int = 0) -> Transform:
        """target <- source at ``stamp_ns`` (see module docstring)."""
        if target == source:
            return Transform()
        up_source, up_target = self.path_to_root(source), self.path_to_root(target)
        common = next((f for f in up_source if f in set(up_target)), None)
        if common is None:
            raise ConnectivityError(f"no transform between {target!r} and {source!r}: "
                                    f"{source!r} is under {up_source[-1]!r}, "
                                    f"{target!r} under {up_target[-1]!r}")
        to_common_from_source = Transform()
        for frame in up_source[:up_source.index(common)]:
            to_common_from_source = self._hop(frame, stamp_ns, max_extrapolation_ns) * to_common_from_source
        to_common_from_target = Transform()
        for frame in up_target[:up_target.index(common)]:
            to_common_from_target = self._hop(frame, stamp_ns, max_extrapolation_ns) * to_common_from_target
        return to_common_from_target.inverse() * to_common_from_source

    def can_transform(self, target: str, source: str, stamp_ns: int | None = None,
                      max_extrapolation_ns: int = 0) -> bool:
        try:
            self.lookup(target, source, stamp_ns, max_extrapolation_ns)
        except TransformError:
            return False
        return True
