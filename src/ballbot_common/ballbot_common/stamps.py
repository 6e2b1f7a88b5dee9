"""Stamp rules shared by the nodes that pair messages of one control tick (ROS-free)."""
from __future__ import annotations

from typing import Iterable

__all__ = ["newest_at_or_before"]


def newest_at_or_before(stamps: Iterable[int], due: int) -> int | None:
    """The newest stamp (ns) that is not after ``due``, else None: the message a tick
    uses from a stream it takes with a lag (the one stamped ``due``, or the newest
    older one if that one never came; never a newer one, whatever arrived first)."""
    best = None
    for s in stamps:
        if s <= due and (best is None or s > best):
            best = s
    return best
