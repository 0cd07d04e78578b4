"""The dashboard's assistance widgets without a browser: the selector and the parameter
sliders (through the API's validated path), the panel's text, and the ghost arm and the
joint-space marker driven from the strategy's target.

The loop runs no thread and the dashboard no update thread: the test ticks the loop on
a simulated clock and calls the dashboard's update once itself."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from app.control.assist import assist_names, select_assist
from app.control.assist.fields import assist_fields
from app.core.clock import SimClock
from app.live.dashboard import Dashboard
from app.live.dashboard._assist_panel import assist_html
from app.live.loop import ControlLoop, LoopConfig
from app.live.publisher import AssistView
from app.live.settings import apply_settings, read_settings


@pytest.fixture
def built() -> Iterator[tuple[ControlLoop, Dashboard, SimClock]]:
    clock = SimClock()
    loop = ControlLoop(LoopConfig(task="waypoints", auto_dpcc_after=0), clock=clock, sleep=clock.advance)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    dash = Dashboard(loop, port=0)
    dash.server = server  # built, not started: no update thread
    try:
        dash._build(server)
        yield loop, dash, clock
    finally:
        server.stop()
        loop.stop()


def _ticks(loop: ControlLoop, clock: SimClock, n: int) -> None:
    for _ in range(n):
        loop.tick()
        clock.advance(1 / 30)


def _update(dash: Dashboard) -> None:
    """One pass of the dashboard's update, every part due."""
    dash._tick({"space": 0.0, "trace": 0.0, "status": 0.0, "sync": 0.0}, -1)


def _settings_events(loop: ControlLoop) -> list[dict[str, Any]]:
    return [e.data for e in loop.session.events if e.kind == "settings"]


def test_the_selector_offers_every_assistance_and_rebuilds_the_sliders(built: Any) -> None:
    loop, dash, _ = built
    ac = dash.controls.assist
    assert tuple(ac.selector.options) == tuple(assist_names()) and ac.selector.value == "paper"
    assert ac.sliders == {}  # paper has no parameters
    ac.selector.value = "blend"  # as a browser sends it: the callback applies it
    assert loop.session.assist.selection == select_assist("blend")
    assert list(ac.sliders) == list(assist_fields("blend").names)
    for name, sl in ac.sliders.items():  # ranges from the strategy's own table
        spec = assist_fields("blend")[name]
        lo, hi, step = spec.widget_range()
        assert (sl.slider.min, sl.slider.max, sl.slider.step) == (lo, hi, step)
        assert sl.slider.value == pytest.approx(getattr(select_assist("blend").params, name))
    ac.selector.value = "none"
    assert loop.session.assist.selection.name == "none" and ac.sliders == {}
    assert [e["assist"]["name"] for e in _settings_events(loop)] == ["blend", "none"]


def test_a_slider_applies_when_committed_and_a_refusal_changes_nothing(built: Any) -> None:
    loop, dash, _ = built
    ac = dash.controls.assist
    ac.selector.value = "confidence"
    gain = ac.sliders["gain"]
    gain.debounce_s = 30.0  # only an explicit commit applies in this test
    n0 = len(_settings_events(loop))
    gain.slider.value = 1.5  # dragging: nothing is applied yet
    assert gain.state == "pending" and loop.session.assist.selection.params.gain == 1.0
    assert len(_settings_events(loop)) == n0
    gain.commit()  # the slider rests
    assert loop.session.assist.selection.params.gain == 1.5 and gain.state == "applied"
    assert _settings_events(loop)[-1]["assist"]["params"]["gain"] == 1.5
    before = read_settings(loop)
    gain.slider.value = 4.5  # beyond the range (a browser cannot, a stale page might)
    gain.commit()
    assert gain.state == "refused" and "gain must be in [0, 4]" in gain.marker.content
    assert read_settings(loop) == before


def test_widgets_follow_an_assistance_chosen_through_the_api(built: Any) -> None:
    loop, dash, _ = built
    ac = dash.controls.assist
    apply_settings(loop, {"assist": "multiscale", "assist_params": {"h_max_steps": 80.0}})
    n = len(_settings_events(loop))
    dash.controls.sync()
    assert ac.selector.value == "multiscale" and list(ac.sliders) == list(assist_fields("multiscale").names)
    assert ac.sliders["h_max_steps"].slider.value == 80.0
    apply_settings(loop, {"assist_params": {"h_max_steps": 60.0}})
    dash.controls.sync()
    assert ac.sliders["h_max_steps"].slider.value == 60.0
    assert len(_settings_events(loop)) == n + 1  # showing the loop's values applied nothing back


def test_the_panel_shows_strength_confidence_and_horizon_per_unattended_joint() -> None:
    view = AssistView(name="recommended", strategy="confidence", params={"gain": 1.0},
                      strength=(0.0, 0.42), confidence=(0.0, 0.42), horizon_steps=(0.0, 20.0),
                      horizon_s=(0.0, 0.6667), target_rad=(0.1, 0.2), ghost_rad=(0.1, 0.2))
    text = assist_html(view, ("shoulder", "elbow"), 0, "dpcc")
    assert "<b>Assistance</b> recommended (confidence)" in text and "gain 1" in text
    assert "shoulder: attended" in text
    assert "assisted 0.42 · confidence 0.42 · horizon 20 steps · 0.67 s" in text
    assert 'data-meter="0.42"' in text and "width:42.0%" in text
    paper = view.__class__(**{**view.__dict__, "name": "paper", "strategy": "paper", "params": {},
                              "strength": (1.0, 0.0), "confidence": None})
    text = assist_html(paper, ("shoulder", "elbow"), 1, "dpcc")
    assert "shoulder</b>: assisted 1.00 · always trusts its prediction · no horizon in use" in text
    assert "TPC: no assistance" in assist_html(view, ("shoulder", "elbow"), 0, "tpc")
    assert "not known" in assist_html(None, ("shoulder", "elbow"), 0, "dpcc")


def test_the_ghost_and_the_marker_go_to_the_strategys_target(built: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    loop, dash, clock = built
    apply_settings(loop, {"assist": "multiscale"})
    for _ in range(900):  # until the strategy assists a joint
        _ticks(loop, clock, 1)
        v = loop.snapshot.assist
        if v is not None and max(v.strength) > 0:
            break
    snap = loop.snapshot
    view = snap.assist
    assert view is not None and view.target_rad is not None and max(view.strength) > 0
    j = int(np.argmax(view.strength))
    assert view.target_rad[j] != snap.prediction_rad[j]
    posed: list[Any] = []
    monkeypatch.setattr(dash.scene, "set_pose", lambda *a, **k: posed.append(a))
    _update(dash)
    assert posed and posed[-1][1] == view.ghost_rad  # the ghost arm
    x, *ys = dash.joint_space.handle.data
    names = [s["label"] for s in dash.joint_space.handle.series]
    y = ys[names.index("prediction") - 1]
    keep = ~np.isnan(y)
    np.testing.assert_allclose(np.column_stack([x[keep], y[keep]]), [view.ghost_rad])  # the joint-space marker
    assert 'data-meter="' in dash.assist_panel.html.content and "multiscale" in dash.assist_panel.html.content
