"""The dashboard and the input page in a real (headless) Chromium.

One loop, one dashboard, one API server and one browser for the module. The 3-D
view renders through SwiftShader (software WebGL), which is slow: the motion is
paused before screenshots. Set ``DPCC_SCREENSHOT_DIR`` to keep the screenshots.

The loop runs on a :class:`ScaledClock`: real time, except in the clinician's
end-to-end session, where the loop's clock runs at :data:`E2E_CLOCK_RATE` times real
time so the simulated user's two circuits (about 60 s of loop time) do not take a
minute of the suite. The loop, the simulated arm and user all read that one clock,
so the session is the same, only sooner; the page and the browser are untouched.
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium on PATH"),
]

playwright_sync = pytest.importorskip("playwright.sync_api")
uvicorn = pytest.importorskip("uvicorn")
Image = pytest.importorskip("PIL.Image")

from app.live.api import create_app  # noqa: E402
from app.live.dashboard import Dashboard  # noqa: E402
from app.live.loop import ControlLoop, LoopConfig  # noqa: E402
from app.live.session_service import stop_session  # noqa: E402
from app.live.settings import apply_settings, read_settings  # noqa: E402
from tests.waiting import poll_until  # noqa: E402

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1280, "height": 820}
"""Software WebGL renders every pixel on the CPU: a modest window keeps the suite quick."""


class ScaledClock:
    """The monotonic clock, running ``rate`` times as fast from the moment :meth:`set_rate`
    is called (continuous: it never jumps). ``sleep`` sleeps that much less real time."""

    def __init__(self) -> None:
        self._base = (0.0, time.monotonic(), 1.0)  # (clock at m0, m0, rate): replaced as a whole

    def now(self) -> float:
        t0, m0, rate = self._base
        return t0 + (time.monotonic() - m0) * rate

    def set_rate(self, rate: float) -> None:
        m = time.monotonic()
        t0, m0, old = self._base
        self._base = (t0 + (m - m0) * old, m, float(rate))

    def sleep(self, dt_s: float) -> None:
        time.sleep(max(0.0, dt_s) / self._base[2])


E2E_CLOCK_RATE = 3.0
"""How much faster than real time the loop runs during the clinician's session test."""


def wait_for(cond: Callable[[], bool], timeout_s: float = 10.0, every_s: float = 0.05) -> bool:
    return poll_until(cond, timeout_s, every_s)


def set_running(loop: ControlLoop, running: bool) -> None:
    loop.call(lambda: loop.set_running(running))


_TWO_FRAMES = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"


def settle(system: System, page: object, frame_url: str | None = None) -> None:
    """Before a screenshot of a still arm: the dashboard has sent its latest pose (two of its
    own update ticks after this call) and the page (or its frame at ``frame_url``) has
    painted it (two animation frames). Replaces a fixed pause of 1-2 s."""
    n = system.dashboard.ticks
    assert wait_for(lambda: system.dashboard.ticks >= n + 2, 5.0), "the dashboard stopped updating"
    target = page
    if frame_url is not None:
        target = next((f for f in page.frames if f.url.startswith(frame_url)), None)  # type: ignore[attr-defined]
        assert target is not None, [f.url for f in page.frames]  # type: ignore[attr-defined]
    target.evaluate(_TWO_FRAMES)  # type: ignore[attr-defined]


def count_syncs(system: System, monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The times of the dashboard's settings sync passes (4 Hz, its own thread) from now on."""
    syncs: list[float] = []
    sync = system.dashboard.controls.sync

    def counted(task_name: str) -> None:
        sync(task_name)
        syncs.append(time.monotonic())

    monkeypatch.setattr(system.dashboard.controls, "sync", counted)
    return syncs


def holding(system: System) -> bool:
    """The loop commands no joint (the user's input reached it as zero)."""
    return not any(system.loop.snapshot.command_rad_s)


@dataclass
class System:
    loop: ControlLoop
    clock: ScaledClock
    dashboard: Dashboard
    api_url: str
    shots: Path

    @property
    def dashboard_url(self) -> str:
        return f"http://127.0.0.1:{self.dashboard.port}/"


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[System]:
    clock = ScaledClock()
    loop = ControlLoop(LoopConfig(task="waypoints", auto_dpcc_after=None,
                                  record_dir=tmp_path_factory.mktemp("sessions")), clock=clock, sleep=clock.sleep)
    loop.start()
    dash = Dashboard(loop, port=0)
    dash.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(loop, viser_port=dash.port), host="127.0.0.1", port=port,
                                           log_level="warning", ws="websockets-sansio"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="api", daemon=True)
    thread.start()
    assert wait_for(lambda: server.started, 10.0), "the API did not start"
    dash.api_url = f"http://127.0.0.1:{port}"
    shots = Path(os.environ.get("DPCC_SCREENSHOT_DIR") or tmp_path_factory.mktemp("screens"))
    shots.mkdir(parents=True, exist_ok=True)
    try:
        yield System(loop, clock, dash, f"http://127.0.0.1:{port}", shots)
    finally:
        server.should_exit = True
        thread.join(timeout=10.0)
        dash.stop()
        loop.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with playwright_sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="class")
def dashboard_page(system: System, browser: object) -> Iterator[object]:
    """The dashboard in a page of its own, closed after the dashboard tests (two software-
    rendered 3-D views at once would slow everything down)."""
    context = browser.new_context(viewport=VIEWPORT)  # type: ignore[attr-defined]
    page = context.new_page()
    page.goto(system.dashboard_url)
    assert wait_for(lambda: len(system.dashboard.server.get_clients()) > 0, 20.0), "no client reached viser"
    page.get_by_text("DPCC gain k", exact=True).wait_for(timeout=20_000)
    try:
        yield page
    finally:
        context.close()


_NO_VIEW = """document.addEventListener("DOMContentLoaded", () => {
    const style = document.createElement("style");
    style.textContent = 'div:has(> div > div > canvas[data-engine^="three.js"]) { display: none !important; }';
    document.head.appendChild(style);
});"""


@pytest.fixture
def panels_page(system: System, browser: object) -> Iterator[object]:
    """The dashboard in a page of its own whose 3-D view is never shown (the view's box
    ``display: none`` from the start, so viser, seeing its canvas out of view, draws
    nothing), for a test of the panels. Software WebGL draws on the CPU: with the view
    shown, each Playwright action on a panel (a click, a key) waited for the busy renderer
    (four typed settings: ~26 s with the view, ~5 s without, side by side under load). The
    view is the subject of the other dashboard tests. (Hiding a canvas with ``visibility``
    instead stalled Chromium's frames for tens of seconds, on other pages too.)"""
    context = browser.new_context(viewport=VIEWPORT)  # type: ignore[attr-defined]
    context.add_init_script(_NO_VIEW)
    page = context.new_page()
    page.goto(system.dashboard_url)
    page.get_by_text("DPCC gain k", exact=True).wait_for(timeout=20_000)
    assert page.evaluate("""() => [...document.querySelectorAll('canvas[data-engine^="three.js"]')]
        .every(c => c.offsetParent === null)"""), "the 3-D view is shown"
    try:
        yield page
    finally:
        context.close()


TYPED_CASES = (
    ("k", "DPCC gain k", "0.1"),  # the case: 0.1 landed as 0.105
    ("gamma", "GVF discount γ", "0.9"),
    ("lambda", "Trace decay λ", "0.85"),
    ("alpha", "Step size α", "0.15"),
    ("user_speed_rad_s", "User speed (rad/s)", "0.25"),
    ("hold_after_toggle_s", "Hold after toggle (s)", "0.45"),
    ("deadband", "Signal deadband", "0.08"),
    ("automation_speed_cap_rad_s", "Automation speed cap (rad/s)", "0.75"),
    ("rate_hz", "Loop rate (Hz)", "25"),
    ("input_timeout_s", "Input timeout (s)", "0.35"),
)
"""(setting, label, what is typed): every numeric setting of the dashboard."""


def field_input(page: object, label: str) -> object:
    """The input beside a viser label."""
    return page.get_by_text(label, exact=True).locator(  # type: ignore[attr-defined]
        "xpath=ancestor::div[.//input[not(@type='hidden')]][1]").locator("input:not([type=hidden])").first


def retype(inp: object, text: str, *, enter: bool, key_delay_ms: float = 100) -> None:
    """Clear the field and type ``text`` one key at a time, then Enter (or just stop)."""
    inp.click()  # type: ignore[attr-defined]
    inp.press("Control+a")  # type: ignore[attr-defined]
    inp.press("Backspace")  # type: ignore[attr-defined]
    # Cleared, as a person sees before typing. (The dashboard's sync once put the old value
    # back into a field just cleared, "3025" then typed: fixed in _fields.TypedField.sync.)
    assert wait_for(lambda: inp.input_value() == "", 2.0), inp.input_value()  # type: ignore[attr-defined]
    inp.press_sequentially(text, delay=key_delay_ms)  # type: ignore[attr-defined]
    if enter:
        time.sleep(key_delay_ms / 1e3)  # a person's pause before Enter: part of the typing under test
        inp.press("Enter")  # type: ignore[attr-defined]


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.int16)


# -- the dashboard ---------------------------------------------------------------------


class TestDashboard:
    """The dashboard page: the arm renders, a slider drives the loop, the traces stream."""

    def test_dashboard_renders_the_arm(self, system: System, dashboard_page: object) -> None:
        page = dashboard_page
        set_running(system.loop, False)
        # The 3-D view lies between the plots (docked left, 390 px) and the controls (right,
        # 350 px); look at its centre, away from the "software WebGL" toast at the top left.
        clip = {"x": 430, "y": 200, "width": 460, "height": 480}
        shot = lambda: _png(page.screenshot(clip=clip))  # type: ignore[attr-defined]  # noqa: E731
        settle(system, page)
        # The arm's meshes may still be loading (this was a fixed 1 s pause): wait for a shot
        # with coloured pixels, the last assertion below.
        shots = [shot()]

        def arm_drawn() -> bool:
            if ((shots[-1].max(axis=2) - shots[-1].min(axis=2)) > 60).mean() > 0.005:
                return True
            shots.append(shot())
            return False

        wait_for(arm_drawn, 15.0, 0.2)
        with_arm = shots[-1]
        page.screenshot(path=str(system.shots / "dashboard.png"))  # type: ignore[attr-defined]
        scene = system.dashboard.scene
        scene.arm.vurdf.show_visual = False
        scene.ghost.vurdf.show_visual = False
        try:
            assert wait_for(lambda: np.abs(shot() - with_arm).max() > 60, 15.0, 0.5)
            without = shot()
        finally:
            scene.arm.vurdf.show_visual = True
            scene.ghost.vurdf.show_visual = True
        changed = (np.abs(with_arm - without).max(axis=2) > 40).mean()
        # The arm covers a good part of the centre; hiding it changes those pixels.
        assert changed > 0.01, f"only {changed:.3%} of the centre changed when the arm was hidden"
        # And the arm is not background: coloured (saturated) pixels where it was.
        sat = with_arm.max(axis=2) - with_arm.min(axis=2)
        assert (sat > 60).mean() > 0.005


    def test_traces_receive_data(self, system: System, dashboard_page: object) -> None:
        page = dashboard_page
        set_running(system.loop, True)
        dash = system.dashboard
        assert wait_for(lambda: np.isfinite(dash.traces.joint_plots[0].data[1]).sum() > 20, 10.0)
        assert np.isfinite(dash.traces.td_plot.data[1]).any()
        # The ideal outcome is known for the older part of the window only.
        ideal = dash.traces.joint_plots[0].data[2]
        assert np.isfinite(ideal).any() and np.isnan(ideal[-1])
        page.get_by_role("tab", name="Learning").click()  # type: ignore[attr-defined]
        count_points = """() => Object.values(window.__viserTestpoints?.uplots ?? {})
            .map(u => u.chart.data[0].length).filter(n => n > 20).length"""
        assert wait_for(lambda: page.evaluate(count_points) >= 3, 15.0, 0.5)  # type: ignore[attr-defined]
        assert page.locator(".uplot canvas").count() >= 3  # type: ignore[attr-defined]
        set_running(system.loop, False)
        settle(system, page)
        page.screenshot(path=str(system.shots / "dashboard_learning.png"))  # type: ignore[attr-defined]
        page.get_by_role("tab", name="Joint space").click()  # type: ignore[attr-defined]


# -- the dashboard's panels (the 3-D view hidden) ------------------------------------------


def test_typed_settings_land_exactly_as_typed(system: System, panels_page: object,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Every numeric setting, typed key by key as a person types (100 ms a key): committed
    by Enter or by a pause, the loop gets exactly the typed number. (On
    :func:`panels_page`: the fields are the subject, not the 3-D view.)"""
    page = panels_page
    before = read_settings(system.loop)
    set_running(system.loop, False)  # software WebGL: a still arm keeps the page's timers honest
    more = page.get_by_text("More settings", exact=True)  # type: ignore[attr-defined]
    more.click()
    try:
        for i, (key, label, text) in enumerate(TYPED_CASES):
            inp = field_input(page, label)
            retype(inp, text, enter=i % 2 == 0)  # every other one by a pause (no Enter)
            got = lambda: read_settings(system.loop)[key]  # noqa: E731
            want = float(text)
            field = system.dashboard.controls.typed[key if key != "lambda" else "lambda_"]
            assert wait_for(lambda: (got()[0] if isinstance(got(), list) else got()) == want, 10.0), \
                (key, got(), field.state, field.text.value, inp.input_value())
            marker = page.locator(f'[data-setting="{key}"]')  # type: ignore[attr-defined]
            assert wait_for(lambda: marker.get_attribute("data-state") == "applied", 5.0), \
                (key, field.state, field.text.value, marker.get_attribute("data-state"))
            assert inp.input_value() == text  # the field shows what was typed
        page.screenshot(path=str(system.shots / "dashboard_settings.png"))  # type: ignore[attr-defined]
        # Refused: the reason beside the field, the typed text kept, nothing changed.
        for text, reason in (("1.5", "k must be in (0, 1], got 1.5"), ("0,x", "is not a number")):
            n_events = len(system.loop.session.events)
            inp = field_input(page, "DPCC gain k")
            retype(inp, text, enter=True)
            marker = page.locator('[data-setting="k"]')  # type: ignore[attr-defined]
            assert wait_for(lambda: marker.get_attribute("data-state") == "refused", 5.0)
            assert reason in marker.text_content()
            assert read_settings(system.loop)["k"] == 0.1
            assert [e for e in system.loop.session.events[n_events:] if e.kind == "settings"] == []
            # The dashboard's sync leaves a refused field alone: two of its passes later
            # (4 Hz, its own thread) the typed text is still there.
            syncs = count_syncs(system, monkeypatch)
            assert wait_for(lambda: len(syncs) >= 2, 5.0), "the dashboard's sync stopped"
            assert inp.input_value() == text
    finally:
        more.click()
        apply_settings(system.loop, {k: v for k, v in before.items()})


# -- the input page ------------------------------------------------------------------------


@pytest.fixture(scope="class")
def input_page(system: System, browser: object) -> Iterator[object]:
    # Without the dashboard iframe: software WebGL would starve the page's timers.
    context = browser.new_context(viewport=VIEWPORT)  # type: ignore[attr-defined]
    context.add_init_script("""
        window.__spoken = [];
        if (window.speechSynthesis) {
            window.speechSynthesis.speak = (u) => window.__spoken.push(u.text);
        }""")
    page = context.new_page()
    page.goto(f"{system.api_url}/static/index.html?dashboard=off")
    page.locator("#conn-input.up").wait_for(timeout=10_000)
    page.locator("#conn-state.up").wait_for(timeout=10_000)
    try:
        yield page
    finally:
        context.close()


def _drive_from(system: System, page: object) -> None:
    """This input page drives and the loop runs: each input-page test sets that up itself,
    so it passes on its own and in any order (on xdist too)."""
    if read_settings(system.loop)["input_source"] != "browser":
        page.get_by_role("button", name="Drive from this browser").click()  # type: ignore[attr-defined]
        assert wait_for(lambda: read_settings(system.loop)["input_source"] == "browser", 5.0)
        page.get_by_role("button", name="This browser is driving").wait_for(timeout=5000)  # type: ignore[attr-defined]
    set_running(system.loop, True)


def _why_still(system: System) -> str:
    """What the loop saw, for a failure message: a latched fault, the input's source and age."""
    s = system.loop.snapshot
    return (f"fault={s.fault!r} input_source={s.input_source} input_age_s={s.input_age_s} running={s.running} "
            f"timing: overruns {s.timing.overruns} of {s.timing.ticks} ticks")


def _attended(system: System) -> tuple[int, float]:
    s = system.loop.snapshot
    return s.attended_index, s.angles_rad[s.attended_index]


class TestInputPage:
    """The input page without its iframe: keyboard, focus loss, toggle and speech."""

    def test_holding_arrow_up_moves_the_attended_joint(self, system: System, input_page: object) -> None:
        page = input_page
        apply_settings(system.loop, {"input_source": "sim"})
        page.get_by_role("button", name="Drive from this browser").click()  # type: ignore[attr-defined]
        assert wait_for(lambda: read_settings(system.loop)["input_source"] == "browser", 5.0)
        page.get_by_role("button", name="This browser is driving").wait_for(timeout=5000)  # type: ignore[attr-defined]
        set_running(system.loop, True)
        step0 = system.loop.snapshot.step
        assert wait_for(lambda: system.loop.snapshot.running and system.loop.snapshot.step >= step0 + 3, 5.0), \
            _why_still(system)  # running, and holding: no input yet
        i, before = _attended(system)
        hi = system.loop.session.task.hi_rad[i]
        key, sign = ("ArrowUp", +1.0) if before < hi - 0.1 else ("ArrowDown", -1.0)
        page.locator("#pad").click()  # type: ignore[attr-defined]
        page.keyboard.down(key)  # type: ignore[attr-defined]
        # Held for at most 1 s (real time: the page's key repeat and input rate), until it moved.
        wait_for(lambda: sign * (_attended(system)[1] - before) > 0.03, 1.0)
        page.keyboard.up(key)  # type: ignore[attr-defined]
        assert wait_for(lambda: holding(system), 3.0), _why_still(system)  # the release reached the loop
        j, after = _attended(system)
        assert j == i
        assert sign * (after - before) > 0.03, f"{key} for 1 s moved joint {i} from {before:.3f} to {after:.3f}"
        # Released: the arm holds.
        still = _attended(system)[1]
        time.sleep(0.5)  # an absence over real time: nothing moves for 0.5 s
        assert abs(_attended(system)[1] - still) < 1e-3


    def test_blur_stops_the_input(self, system: System, input_page: object) -> None:
        page = input_page
        _drive_from(system, page)
        page.locator("#pad").click()  # type: ignore[attr-defined]
        i, before = _attended(system)
        hi, lo = system.loop.session.task.hi_rad[i], system.loop.session.task.lo_rad[i]
        key = "ArrowUp" if before < (hi + lo) / 2 else "ArrowDown"
        page.keyboard.down(key)  # type: ignore[attr-defined]
        assert wait_for(lambda: abs(_attended(system)[1] - before) > 0.01, 3.0), _why_still(system)
        page.evaluate("window.dispatchEvent(new Event('blur'))")  # type: ignore[attr-defined]
        assert wait_for(lambda: holding(system), 3.0), _why_still(system)  # the blur reached the loop
        held = _attended(system)[1]
        time.sleep(0.6)  # an absence over real time: with the key still down, nothing moves for 0.6 s
        page.keyboard.up(key)  # type: ignore[attr-defined]
        assert abs(_attended(system)[1] - held) < 2e-3, "the arm kept moving after the page lost focus"


    def test_space_toggles_and_speaks_the_new_joint(self, system: System, input_page: object) -> None:
        page = input_page
        _drive_from(system, page)
        page.locator("#pad").click()  # type: ignore[attr-defined]
        i, _ = _attended(system)
        page.keyboard.press("Space")  # type: ignore[attr-defined]
        assert wait_for(lambda: _attended(system)[0] != i, 3.0), _why_still(system)
        name = system.loop.snapshot.attended
        assert wait_for(lambda: page.locator("#attended").text_content() == name.replace("_", " "), 3.0)  # type: ignore[attr-defined]
        assert wait_for(lambda: name.replace("_", " ") in page.evaluate("window.__spoken"), 3.0)  # type: ignore[attr-defined]
        set_running(system.loop, False)
        page.screenshot(path=str(system.shots / "input_pad.png"))  # type: ignore[attr-defined]


# -- the input page: fault reset ------------------------------------------------------


def test_input_page_fault_banner_explains_and_resets(system: System, browser: object) -> None:
    context = browser.new_context(viewport=VIEWPORT)  # type: ignore[attr-defined]
    try:
        page = context.new_page()
        page.goto(f"{system.api_url}/static/index.html?dashboard=off")
        page.locator("#conn-state.up").wait_for(timeout=10_000)
        system.loop.call(lambda: system.loop.backend.inject_fault("nan"))
        assert wait_for(lambda: system.loop.snapshot.fault is not None, 5.0)
        banner = page.locator("#fault")
        banner.wait_for(state="visible", timeout=5000)
        assert wait_for(lambda: "call the engineer" in (page.locator("#fault-help").text_content() or ""), 5.0)
        assert wait_for(lambda: "Reset fault" in (page.locator("#next-step").text_content() or ""), 5.0)
        page.screenshot(path=str(system.shots / "input_fault.png"))
        page.get_by_role("button", name="Reset fault").click()
        assert wait_for(lambda: system.loop.snapshot.fault is None, 5.0)
        banner.wait_for(state="hidden", timeout=5000)
    finally:
        system.loop.call(lambda: system.loop.backend.clear_faults())
        system.loop.call(system.loop.session.clear_fault)
        context.close()


@dataclass
class EmbeddedPage:
    page: object
    clients_before: int
    """viser's clients before the page opened (its iframe adds one)."""


@pytest.fixture(scope="class")
def embedded_page(system: System, browser: object) -> Iterator[EmbeddedPage]:
    """The input page with the dashboard in its iframe, opened once for the tests that look
    at it (each loads a software-rendered 3-D view: about 10 s). At 1366x768, a laptop."""
    context = browser.new_context(viewport={"width": 1366, "height": 768})  # type: ignore[attr-defined]
    try:
        page = context.new_page()
        n_clients = len(system.dashboard.server.get_clients())
        page.goto(f"{system.api_url}/")  # redirects to /static/index.html
        page.locator("#conn-state.up").wait_for(timeout=10_000)
        yield EmbeddedPage(page, n_clients)
    finally:
        context.close()


class TestEmbeddedDashboard:
    """The input page beside its dashboard iframe: layout at 1366x768 and 1600x1000."""

    def test_drive_button_is_above_the_fold_at_1366x768(self, system: System, embedded_page: EmbeddedPage) -> None:
        page = embedded_page.page
        page.set_viewport_size({"width": 1366, "height": 768})  # type: ignore[attr-defined]
        button = page.locator("#use-browser")  # type: ignore[attr-defined]
        box = button.bounding_box()
        assert box is not None and box["y"] + box["height"] <= 768, box
        # One status: beside the dashboard the page shows no second readout.
        assert page.locator("#readout").is_hidden()  # type: ignore[attr-defined]
        page.frame_locator("#dashboard").get_by_text("DPCC gain k", exact=True).wait_for(timeout=30_000)  # type: ignore[attr-defined]
        set_running(system.loop, False)
        settle(system, page, system.dashboard_url)
        page.screenshot(path=str(system.shots / "input_page_1366x768.png"))  # type: ignore[attr-defined]

    def test_input_page_embeds_the_dashboard(self, system: System, embedded_page: EmbeddedPage) -> None:
        page = embedded_page.page
        # Wide enough for the side-by-side layout (narrower windows stack the pad below).
        page.set_viewport_size({"width": 1600, "height": 1000})  # type: ignore[attr-defined]
        frame = page.locator("#dashboard")  # type: ignore[attr-defined]
        assert wait_for(lambda: frame.get_attribute("src") == system.dashboard_url, 10.0)
        assert wait_for(lambda: len(system.dashboard.server.get_clients()) > embedded_page.clients_before, 20.0)
        page.frame_locator("#dashboard").get_by_text("DPCC gain k", exact=True).wait_for(timeout=20_000)  # type: ignore[attr-defined]
        settle(system, page, system.dashboard_url)
        page.locator("#pad").click()  # type: ignore[attr-defined]
        page.screenshot(path=str(system.shots / "input_page.png"))  # type: ignore[attr-defined]


# -- a clinician's session, end to end ----------------------------------------------------------


def test_clinician_runs_a_short_protocol_clears_a_fault_and_gets_the_report(system: System, browser: object) -> None:
    """From the dashboard only: name the participant and session, pick a 1 + 1 protocol,
    start (the simulated user drives), clear an injected fault with the Reset button,
    wait for the end, write the report and download it. Prints the time from opening
    the page to the first circuit (real seconds, with the loop's clock at
    :data:`E2E_CLOCK_RATE` times real time)."""
    loop = system.loop
    if loop.plan is not None:
        stop_session(loop)
    apply_settings(loop, {"input_source": "sim"})
    context = browser.new_context(viewport={"width": 1366, "height": 768})  # type: ignore[attr-defined]
    system.clock.set_rate(E2E_CLOCK_RATE)
    try:
        page = context.new_page()
        t_open = time.monotonic()
        page.goto(system.dashboard_url)
        page.get_by_text("Participant", exact=True).wait_for(timeout=30_000)
        t_ready = time.monotonic()
        retype(field_input(page, "Participant"), "P07", enter=False)
        retype(field_input(page, "Session name"), "e2e-1", enter=False)
        page.get_by_text("Protocol", exact=True).locator("xpath=ancestor::div[.//input][1]").locator(
            "input:not([type=hidden])").first.click()
        page.get_by_role("option", name="demo (1 training + 1 assisted)").click()
        assert wait_for(lambda: system.dashboard.session_panel.train.value == 1
                        and system.dashboard.session_panel.assisted.value == 1, 5.0)
        assert wait_for(lambda: system.dashboard.session_panel.participant.value == "P07"
                        and system.dashboard.session_panel.session.value == "e2e-1", 5.0), \
            (system.dashboard.session_panel.participant.value, system.dashboard.session_panel.session.value)
        page.get_by_role("button", name="Start session").click()
        t_start = time.monotonic()
        assert wait_for(lambda: loop.plan is not None and loop.plan.state == "running", 10.0)
        plan = loop.plan
        assert plan is not None and plan.participant == "P07" and plan.session == "e2e-1"
        assert plan.folder is not None and Path(plan.folder).parent.name == "P07"
        progress = page.get_by_text("training: circuit 1 of 1", exact=False).first
        progress.wait_for(timeout=10_000)
        assert wait_for(lambda: bool(loop.snapshot.task.get("in_circuit")), 60.0, 0.2)
        t_circuit_start = time.monotonic()
        assert wait_for(lambda: loop.plan is not None and loop.plan.circuits_done >= 1, 120.0, 0.2)
        t_first_done = time.monotonic()
        # The plan (live) counts the circuit on the tick that switches the mode; the
        # snapshot read here is published after that tick.
        assert wait_for(lambda: loop.snapshot.mode == "dpcc", 5.0), loop.snapshot.mode
        # A fault in the assisted circuit: the red banner explains, the Reset button clears it.
        system.loop.call(lambda: system.loop.backend.inject_fault("nan"))
        assert wait_for(lambda: loop.snapshot.fault is not None, 5.0)
        reset = page.get_by_role("button", name="Reset fault")
        reset.wait_for(state="visible", timeout=10_000)
        page.get_by_text("press Reset fault", exact=False).first.wait_for(timeout=10_000)
        set_running(loop, False)
        settle(system, page)
        page.screenshot(path=str(system.shots / "dashboard_fault.png"))
        set_running(loop, True)
        reset.click()
        assert wait_for(lambda: loop.snapshot.fault is None, 10.0)
        reset.wait_for(state="hidden", timeout=10_000)
        assert wait_for(lambda: loop.plan is not None and loop.plan.state == "done", 120.0, 0.2)
        t_done = time.monotonic()
        page.get_by_text("Session finished", exact=False).first.wait_for(timeout=10_000)
        page.screenshot(path=str(system.shots / "dashboard_session_done.png"))
        print(f"\nclinician e2e (loop clock at {E2E_CLOCK_RATE:g}x): page open -> panel ready {t_ready - t_open:.1f} s, -> Start {t_start - t_open:.1f} s, "
              f"-> first circuit under way {t_circuit_start - t_open:.1f} s, -> first circuit done "
              f"{t_first_done - t_open:.1f} s, -> protocol done {t_done - t_open:.1f} s")
        (system.shots / "e2e_times.json").write_text(json.dumps({
            "panel_ready_s": t_ready - t_open, "start_clicked_s": t_start - t_open,
            "first_circuit_started_s": t_circuit_start - t_open, "first_circuit_done_s": t_first_done - t_open,
            "protocol_done_s": t_done - t_open, "loop_clock_rate": E2E_CLOCK_RATE}))
        page.get_by_role("button", name="Report").click()
        message = page.locator('[data-testid="session-message"]')
        assert wait_for(lambda: "report" in (message.text_content() or "").lower()
                        and "writing" not in (message.text_content() or "").lower(), 120.0, 0.5)
        if importlib.util.find_spec("app.experiment.report") is None:
            assert "report not available" in (message.text_content() or "")
            pytest.skip("app.experiment.report (report14) is not merged yet: the download is checked at merge")
        link = page.locator('[data-testid="report-link"]')
        link.wait_for(timeout=10_000)
        href = link.get_attribute("href")
        assert href is not None and href.startswith(system.api_url)
        r = context.request.get(href)
        assert r.ok and "<html" in r.text().lower()
    finally:
        system.clock.set_rate(1.0)
        set_running(loop, True)
        context.close()
