"""Where the object of a pick-and-place circuit is (issue 10): still at the pick-up
waypoint, in the hand, or put down at the release waypoint.

A waypoint task's legs may grip (``"grasp": "close"``) and release (``"open"``) an
object (:mod:`app.tasks.waypoints`). The task reports whether it is ``carrying`` and
which leg it is on; from those and the layout this says where the scene draws the
object. The task itself has no object position (it is scored in joint space): the
object is where the tool tip is at the gripping waypoint, moves with the tip while it
is carried and stays where it was released until the next circuit starts (then it is
drawn back at the pick-up).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

__all__ = ["ObjectPlace", "grasp_legs", "object_place"]

ObjectPlace = tuple[Literal["pick", "hand", "placed"], str | None]
"""Where the object is: at the ``pick`` waypoint, in the ``hand`` (no waypoint) or
``placed`` at the release waypoint, with that waypoint's name."""


def grasp_legs(layout: Mapping[str, Any]) -> tuple[int, int] | None:
    """Indices of the first gripping leg and of the first releasing leg after it
    (None: the layout grips nothing, so there is no object to draw)."""
    legs = list(layout.get("legs", ()))
    close = next((i for i, leg in enumerate(legs) if leg.get("grasp") == "close"), None)
    if close is None:
        return None
    release = next((i for i, leg in enumerate(legs) if i > close and leg.get("grasp") == "open"), None)
    return None if release is None else (close, release)


def object_place(layout: Mapping[str, Any], progress: Mapping[str, Any]) -> ObjectPlace | None:
    """Where the object is for the task ``progress`` (a snapshot's ``task``: ``leg``,
    ``carrying``); None when the layout has no object."""
    legs = grasp_legs(layout)
    if legs is None:
        return None
    close, release = legs
    names = list(layout["legs"])
    if progress.get("carrying"):
        return ("hand", None)
    leg = int(progress.get("leg", -1))
    if leg > release:  # released in this circuit: it stays until the next circuit starts
        return ("placed", str(names[release]["to"]))
    return ("pick", str(names[close]["to"]))
