"""Cheap answers to graph (discovery) questions asked per message (rclpy node, no import).

``node.count_publishers`` is a graph query that costs more than a whole control
period's messages; nodes that ask it per message (is an optional input published at
all?) ask a cached answer instead.
"""
from __future__ import annotations

import time
from typing import Callable

__all__ = ["publisher_count_cache"]


def publisher_count_cache(node, topic: str, every: float = 1.0) -> Callable[[], bool]:
    """A callable returning whether ``topic`` has publishers, re-queried at most every
    ``every`` wall s."""
    state = {"t": -1e9, "value": True}

    def has_publishers() -> bool:
        now = time.monotonic()
        if now - state["t"] >= every:
            state["t"] = now
            state["value"] = node.count_publishers(topic) > 0
        return state["value"]

    return has_publishers
