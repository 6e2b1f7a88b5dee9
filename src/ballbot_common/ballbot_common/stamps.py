"""Stamps, defined once: nanoseconds <-> builtin_interfaces/Time, and the rule for the
message a tick takes from a stream with a lag."""
from __future__ import annotations

from typing import Iterable

__all__ = ["newest_at_or_before", "stamp_ns", "to_stamp"]


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time (or anything with sec, nanosec) in ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def to_stamp(ns: int):
    """builtin_interfaces/Time of ``ns`` nanoseconds."""
    from builtin_interfaces.msg import Time
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def newest_at_or_before(stamps: Iterable[int], due: int) -> int | None:
    """The newest stamp (ns) that is not after ``due``, else None: the message a tick
    uses from a stream it takes with a lag (the one stamped ``due``, or the newest
    older one if that one never came; never a newer one, whatever arrived first)."""
    best = None
    for s in stamps:
        if s <= due and (best is None or s > best):
            best = s
    return best
