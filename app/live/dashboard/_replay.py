"""The dashboard's replay controls: a time slider, play/pause and speed.

Shown instead of the settings controls when the dashboard plays a recorded session
(``serve --replay``, :class:`app.live.replay_source.ReplaySource`): the scene, the
joint-space view, the traces and the status draw the replayed snapshots with their
live code. Nothing here can move an arm: a replay has no backend.

The slider follows the play position (:meth:`ReplayControls.sync`, called by the
dashboard's update thread); writing a widget's value from Python runs its callback at
once with ``client=None``, so the callbacks act only on a person's change (a client).
"""

from __future__ import annotations

from typing import Any

import viser

from app.live.replay_source import REPLAY_SPEEDS, ReplaySource

__all__ = ["ReplayControls", "replay_source"]


def replay_source(source: object) -> ReplaySource | None:
    """The replay the dashboard shows, or None when it shows a running loop."""
    return source if isinstance(source, ReplaySource) else None


def _speed_label(speed: float) -> str:
    return f"{speed:g}x"


class ReplayControls:
    """Slider, play/pause and speed for a :class:`ReplaySource`."""

    def __init__(self, gui: viser.GuiApi, source: ReplaySource) -> None:
        self.source = source
        duration = max(source.duration_s, 1.0 / source.rate_hz)
        self.info = gui.add_markdown(self._info_text())
        # Any: viser's slider handle types ``value`` read-only for mypy, though assigning it works.
        self.slider: Any = gui.add_slider("Time (s)", min=0.0, max=round(duration, 2), step=round(1.0 / source.rate_hz, 4),
                                     initial_value=0.0, hint="Drag to any moment of the recorded session")
        self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.speed = gui.add_dropdown("Speed", options=tuple(_speed_label(s) for s in REPLAY_SPEEDS),
                                      initial_value=_speed_label(1.0))
        self.slider.on_update(self._on_slider)
        self.play_button.on_click(self._on_play)
        self.speed.on_update(self._on_speed)

    def _info_text(self) -> str:
        s = self.source.status()
        state = "playing" if s["playing"] else "paused"
        return (f"**Replay** of `{s['session']}` ({s['task']}, {s['duration_s']:.0f} s, {s['steps']} steps): "
                f"{state} at {s['position_s']:.1f} s, {_speed_label(s['speed'])}. Read-only: nothing moves an arm.")

    def _on_slider(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is None:  # our own sync, not a person
            return
        self.source.seek(float(self.slider.value))

    def _on_play(self, event: viser.GuiEvent[Any]) -> None:
        if self.source.playing:
            self.source.pause()
        else:
            self.source.play()
        self.sync()

    def _on_speed(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is None:
            return
        self.source.set_speed(float(str(self.speed.value).rstrip("x")))

    def sync(self, task_name: str | None = None) -> None:
        """Follow the play position (the update thread calls this; ``task_name`` is unused,
        for the same call as the settings controls)."""
        playing = self.source.playing
        label = "Pause" if playing else "Play"
        if self.play_button.label != label:
            self.play_button.label = label
            self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY
        pos = round(self.source.position_s, 2)
        if abs(float(self.slider.value) - pos) > 1e-6:
            self.slider.value = pos
        text = self._info_text()
        if self.info.content != text:
            self.info.content = text
