"""The live dashboard: a viser server showing the loop's snapshots.

:class:`Dashboard` owns a :class:`viser.ViserServer` (bound to loopback unless
told otherwise) and one update thread. The thread reads the loop's immutable
snapshots and its history copies, never the session's arrays, and on each tick:

* poses the arm and the ghost arm together (``server.atomic()``), every tick;
* redraws the joint-space view at half the update rate;
* redraws the learning traces at ``trace_hz`` and the tip trail at half that,
  when the loop has moved on;
* refreshes the status panel and the circuit table five times a second (only
  what changed is sent);
* polls the settings four times a second so widgets follow changes made through
  the API.

Given a :class:`app.live.replay_source.ReplaySource` instead of a loop (``serve
--replay``), it draws the recorded session with the same code and shows the replay
controls (:mod:`._replay`) in place of the settings.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import viser

from app.live.loop import ControlLoop, Snapshot
from app.live.viser_guard import harden_viser

from app.live import session_service
from ._assist_panel import AssistPanel, ghost_rad
from ._controls import Controls
from ._session_panel import SessionPanel, reset_fault
from ._joint_space import joint_pairs, pair_label
from ._plots import JointSpaceChart, TraceCharts
from ._replay import ReplayControls, replay_source
from ._scene import ArmScene
from ._status import circuits_markdown, status_html

__all__ = ["Dashboard"]

log = logging.getLogger(__name__)

_STATUS_HZ = 5.0
_SYNC_HZ = 4.0
_PATH_S = 10.0
"""How much recent path the joint-space view and the tip trail show."""
_PATH_POINTS = 100


class Dashboard:
    """The viser dashboard of a running :class:`ControlLoop` (see module docstring).

    Args:
        loop: the control loop to show and steer.
        host: interface to bind; loopback by default (viser has no authentication).
        port: viser's port; 0 picks a free one (read the real one from :attr:`port`).
        update_hz: arm pose rate.
        trace_hz: learning-trace rate.
        window_s: how much history the traces show.
        verbose: let viser's websocket server log connections (its start banner always prints).
    """

    def __init__(self, loop: ControlLoop, *, host: str = "127.0.0.1", port: int = 8080,
                 update_hz: float = 30.0, trace_hz: float = 10.0, window_s: float = 20.0,
                 verbose: bool = False) -> None:
        if not (update_hz > 0 and trace_hz > 0 and window_s > 0):
            raise ValueError("update_hz, trace_hz and window_s must be positive")
        self.loop = loop
        self.host = host
        self._port = port
        self.update_hz = float(update_hz)
        self.trace_hz = float(trace_hz)
        self.window_s = float(window_s)
        self._verbose = verbose
        self.api_url: str | None = None
        """The HTTP API's base URL (``serve`` sets it): the Report button links the report there."""
        self.server: viser.ViserServer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._costs_s: deque[float] = deque(maxlen=600)
        self._cpu_s: deque[float] = deque(maxlen=600)
        self.ticks = 0
        """Update-thread iterations so far."""
        self.errors = 0
        """Update-thread iterations that raised (logged, the thread carries on)."""

    # -- lifecycle -------------------------------------------------------------------
    @property
    def port(self) -> int:
        if self.server is None:
            raise RuntimeError("the dashboard is not started")
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def start(self) -> None:
        """Create the server and the widgets and start the update thread (returns at once)."""
        if self.server is not None:
            return
        server = viser.ViserServer(host=self.host, port=self._port, label="DPCC arm", verbose=self._verbose)
        # viser opens a public share tunnel when any client asks: never. (serve calls
        # this again with the API's token, Host and Origin rules.)
        harden_viser(server)
        self.server = server
        try:
            self._build(server)
        except BaseException:
            self.server = None
            server.stop()
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="dashboard", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the update thread and the server (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    def __enter__(self) -> Dashboard:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- measurements ------------------------------------------------------------------
    def update_cost_ms(self) -> dict[str, float]:
        """One update-thread iteration over the last 600: wall time (mean, p99, max; it
        includes waiting for the GIL) and the thread's own CPU time (mean), in ms."""
        c = np.array(self._costs_s) * 1e3 if self._costs_s else np.zeros(1)
        cpu = np.array(self._cpu_s) * 1e3 if self._cpu_s else np.zeros(1)
        return {"mean": float(c.mean()), "p99": float(np.percentile(c, 99)), "max": float(c.max()),
                "cpu_mean": float(cpu.mean()), "n": float(len(self._costs_s))}

    # -- building ----------------------------------------------------------------------
    def _build(self, server: viser.ViserServer) -> None:
        gui = server.gui
        gui.configure_theme(show_share_button=False, show_logo=False, control_width="medium",
                            brand_color=(132, 94, 247))
        gui.set_panel_label("DPCC arm · replay" if replay_source(self.loop) is not None else "DPCC arm · live")
        server.initial_camera.position = (0.78, -0.62, 0.62)
        server.initial_camera.look_at = (0.28, 0.0, 0.28)
        snap = self.loop.snapshot
        self.scene = ArmScene(server, self.loop.config.arm, snap.joints, snap.angles_all_rad)

        # The main panel, docked right: status and controls.
        gui.main_panel.dock_right()
        gui.main_panel.set_width(350)
        self.status = gui.add_html(status_html(snap), order=0)
        self.assist_panel = AssistPanel(gui, order=0.05)  # what the assistance does now, per joint
        replay = replay_source(self.loop)  # serve --replay: replay controls instead of settings
        self._replay = replay
        if replay is None:
            self._build_session_ui(gui)  # fault reset and the clinician's session: live only
        self.controls: Controls | ReplayControls
        with gui.add_folder("Replay" if replay is not None else "Controls", order=1):
            self.controls = ReplayControls(gui, replay) if replay is not None else Controls(gui, self.loop)
            self.ghost_checkbox = gui.add_checkbox("Show prediction ghost", initial_value=True)
            self.trail_checkbox = gui.add_checkbox("Show tip path", initial_value=True)
        self.ghost_checkbox.on_update(lambda _: self.scene.show_ghost(bool(self.ghost_checkbox.value)))
        self.trail_checkbox.on_update(lambda _: self.scene.show_trail(bool(self.trail_checkbox.value)))

        # The plots, docked left: the joint space (with the circuit table) and the learning traces.
        self.plots_panel = gui.add_panel()
        self._space_tab = self.plots_panel.add_tab("Joint space", viser.Icon.CHART_DOTS)
        self._trace_tab = self.plots_panel.add_tab("Learning", viser.Icon.CHART_LINE)
        self.plots_panel.dock_left()
        self.plots_panel.set_width(390)
        self.joint_space: JointSpaceChart | None = None
        self.pair_chooser: Any = None
        """The joint-pair dropdown of the joint-space view (tasks of more than two joints)."""
        self._pair_wanted: tuple[int, int] = (0, 1)
        self.traces: TraceCharts | None = None
        self._legend: Any = None
        self._circuits_folder: Any = None
        self._session: Any = None
        self._on_new_session(snap)

    def _build_session_ui(self, gui: viser.GuiApi) -> None:
        """The fault reset (shown with a fault) and the clinician's Session panel."""
        self.fault_reset = gui.add_button("Reset fault", color="red", icon=viser.Icon.REFRESH_ALERT, order=0.1,
                                          visible=False, hint="Clears the fault after the cause is fixed; "
                                                              "the arm holds until then.")
        self.fault_reset.on_click(lambda _e: self._on_fault_reset())
        self.session_panel = SessionPanel(gui, self.loop, api_url=lambda: self.api_url, order=0.5)

    def _on_fault_reset(self) -> None:
        try:
            still = reset_fault(self.loop)
        except TimeoutError:
            still = "the control loop did not answer"
        if still:
            self.session_panel._say(f"The fault came back at once: {still}", "#e03131")

    def _tick_session(self, snap: Snapshot) -> str:
        """Session widgets follow the loop; the "what to do now" line for the status
        (none in a replay: nobody is to act)."""
        if self._replay is not None:
            return ""
        if self.fault_reset.visible != bool(snap.fault):
            self.fault_reset.visible = bool(snap.fault)
        self.session_panel.refresh()
        return session_service.guidance(self.loop, snap)

    def _on_new_session(self, snap: Snapshot) -> None:
        """(Re)draw everything that depends on the task: a new session (task switch)."""
        assert self.server is not None
        gui = self.server.gui
        self._session = self.loop.session
        layout = self.loop.call(self._session.task.layout)
        if self.joint_space is not None:
            self.joint_space.remove()
        if self._legend is not None:
            self._legend.remove()
        if self.traces is not None:
            self.traces.remove()
        if self.pair_chooser is not None:
            self.pair_chooser.remove()
            self.pair_chooser = None
        joints = list(layout["joints"])
        self._pair_wanted = (0, 1)
        with self._space_tab:
            if len(joints) > 2:  # one plane at a time, chosen here (applied by the update thread)
                labels = {pair_label(joints, p): p for p in joint_pairs(joints)}
                self.pair_chooser = gui.add_dropdown("Joints shown", tuple(labels), order=-1,
                                                     hint="The pair of joints on the chart's axes")

                def choose(_: Any, labels: dict[str, tuple[int, int]] = labels) -> None:
                    self._pair_wanted = labels[str(self.pair_chooser.value)]

                self.pair_chooser.on_update(choose)
            self.joint_space = JointSpaceChart(gui, layout, path_s=_PATH_S, order=0)
            self._legend = gui.add_html(self.joint_space.legend_html(), order=1)
            if self._circuits_folder is None:
                with gui.add_folder("Circuits (Table I)", order=2) as self._circuits_folder:
                    self.circuits = gui.add_markdown(circuits_markdown([]))
        with self._trace_tab:
            self.traces = TraceCharts(gui, layout["joints"], layout["joint_range"], window_s=self.window_s)
        self.scene.set_task(layout, snap.angles_all_rad)
        self._path = np.zeros((0, len(layout["joints"])))
        self._status_text = ""
        self._circuits_text = ""
        self._traced_t_s: float | None = None
        self._trail_count = 0

    def _show_pair(self, pair: tuple[int, int]) -> None:
        """Redraw the joint-space chart in the plane of ``pair`` (on the update thread)."""
        assert self.server is not None and self.joint_space is not None
        layout = self.joint_space.layout
        self.joint_space.remove()
        with self._space_tab:
            self.joint_space = JointSpaceChart(self.server.gui, layout, path_s=_PATH_S, order=0, pair=pair)

    # -- the update thread --------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.update_hz
        next_t = time.monotonic()
        due = {"space": 0.0, "trace": 0.0, "status": 0.0, "sync": 0.0}
        last_step = -1
        while not self._stop.is_set():
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                last_step = self._tick(due, last_step)
            except Exception:
                self.errors += 1
                if self.errors <= 3 or self.errors % 100 == 0:
                    log.exception("dashboard update failed (%d so far)", self.errors)
            self._costs_s.append(time.perf_counter() - t0)
            self._cpu_s.append(time.thread_time() - c0)
            self.ticks += 1
            next_t += period
            now = time.monotonic()
            if next_t < now:  # behind: skip, never burst
                next_t = now + period
            self._stop.wait(next_t - now)

    def _tick(self, due: dict[str, float], last_step: int) -> int:
        server = self.server
        assert server is not None and self.joint_space is not None and self.traces is not None
        snap = self.loop.snapshot
        if self.loop.session is not self._session:
            # A new task: redraw it; this snapshot may still be the old session's.
            self._on_new_session(snap)
            return -1
        now = time.monotonic()
        if snap.step != last_step:
            with server.atomic():
                self.scene.set_pose(snap.angles_all_rad, ghost_rad(snap), snap.angles_rad, snap.task,
                                    attended=snap.attended)
        if now >= due["trace"] and snap.t_s != self._traced_t_s:  # (a loop not ticking: nothing new)
            due["trace"] = now + 1.0 / self.trace_hz
            self._traced_t_s = snap.t_s
            hist = self.loop.history(max(self.window_s, _PATH_S))
            self.traces.update(hist, snap.learner.get("gamma", [0.95]))
            recent = hist["angles_rad"][hist["t_s"] >= snap.t_s - _PATH_S]
            self._path = recent[::-1][::max(1, len(recent) // _PATH_POINTS)][::-1]
            self._trail_count += 1
            if self._trail_count % 2:  # the 3-D trail at half the trace rate
                self.scene.set_trail(self._path, self.scene.urdf_cfg(snap.angles_all_rad))
        if self.pair_chooser is not None and self._pair_wanted != self.joint_space.pair:
            self._show_pair(self._pair_wanted)
        if now >= due["space"]:
            due["space"] = now + 2.0 / self.update_hz
            self.joint_space.update(np.asarray(snap.angles_rad), np.asarray(ghost_rad(snap)),
                                    snap.attended_index, self._path,
                                    touching=bool(snap.task.get("touching", False)), target=snap.task.get("target"))
            title = self.joint_space.title(snap.task, snap.mode)
            if title != self.joint_space.handle.title:
                self.joint_space.handle.title = title
        if now >= due["status"]:
            due["status"] = now + 1.0 / _STATUS_HZ
            text = status_html(snap, dashboard_cost_ms=self.update_cost_ms()["cpu_mean"],
                               next_step=self._tick_session(snap))
            if text != self._status_text:
                self._status_text = text
                self.status.content = text
            self.assist_panel.update(snap)
            md = circuits_markdown(snap.circuits, contacts=snap.task.get("kind") == "maze")
            if md != self._circuits_text:
                self._circuits_text = md
                self.circuits.content = md
        if now >= due["sync"]:
            due["sync"] = now + 1.0 / _SYNC_HZ
            self.controls.sync(str(snap.task.get("name", "")))
        return snap.step
