"""The status panel and the circuit metrics, as text (pure functions of a Snapshot).

Table I of the paper reports, per phase (TPC training, DPCC), the toggles per
circuit (average, standard deviation, minimum), the circuit time (average,
standard deviation, fastest) and, for the maze, the wall contacts.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

from app.live.guidance import fault_help, joint_words
from app.live.loop import Snapshot

__all__ = ["status_html", "circuits_markdown", "phase_stats"]


def _badge(text: str, fg: str, bg: str) -> str:
    return (f'<span style="display:inline-block;padding:2px 8px;margin:0 4px 4px 0;border-radius:10px;'
            f'font-size:12px;font-weight:600;color:{fg};background:{bg}">{html.escape(text)}</span>')


def _signal_bar(signal: float) -> str:
    """A centred bar: the user's signal in [-1, 1]."""
    s = max(-1.0, min(1.0, float(signal))) if math.isfinite(signal) else 0.0
    w = abs(s) * 50.0
    left = 50.0 if s >= 0 else 50.0 - w
    return ('<div style="position:relative;height:8px;border-radius:4px;background:#e9ecef;margin:2px 0 6px 0">'
            '<div style="position:absolute;left:50%;top:-2px;width:1px;height:12px;background:#adb5bd"></div>'
            f'<div style="position:absolute;left:{left:.1f}%;width:{w:.1f}%;height:8px;border-radius:4px;'
            'background:#845ef7"></div></div>')


def _task_line(task: Mapping[str, Any]) -> str:
    circuit = int(task.get("circuit", 0))
    parts = [f"circuit <b>{circuit + 1 if task.get('in_circuit') else circuit}</b>"
             + ("" if task.get("in_circuit") else " (waiting for the start)")]
    target = task.get("target")
    if target is not None:
        label = {"start": "start barrier", "turn": "turn barrier"}.get(str(target), f"waypoint {target}")
        parts.append(f"target <b>{html.escape(label)}</b>")
    if task.get("holding"):
        parts.append('<span style="color:#2f9e44;font-weight:600">holding</span>')
    if task.get("touching"):
        parts.append('<span style="color:#e03131;font-weight:600">touching a wall</span>')
    parts.append(f"toggles {int(task.get('toggles', 0))}")
    if "contacts" in task:
        parts.append(f"contacts {int(task['contacts'])}")
    return " · ".join(parts)


def next_step_html(text: str, plan: Mapping[str, Any] | None) -> str:
    """The "what to do now" line (and the protocol's progress, when a session runs)."""
    progress = ""
    if plan:
        who = f"{plan.get('participant', '')} / {plan.get('session', '')}"
        progress = (f'<div data-testid="progress" style="font-size:12.5px;color:#495057;margin-top:2px">'
                    f'<b>{html.escape(str(plan.get("progress", "")))}</b> · {html.escape(who)} '
                    f'· {html.escape(str(plan.get("state", "")))}</div>')
    return ('<div style="margin:6px 0 2px 0;padding:7px 9px;border-radius:8px;background:#efeafe;'
            'border-left:4px solid #845ef7">'
            '<div style="font-size:10.5px;letter-spacing:.08em;color:#6741d9">WHAT TO DO NOW</div>'
            f'<div data-testid="next-step" style="font-size:14px;font-weight:650;color:#212529">{html.escape(text)}</div>'
            f'{progress}</div>')


def fault_html(fault: str | None) -> str:
    """The red banner: what happened and how to clear it ("" without a fault)."""
    if not fault:
        return ""
    return ('<div data-testid="fault" style="margin:6px 0;padding:7px 9px;border-radius:6px;background:#ffe3e3;'
            f'color:#c92a2a"><div style="font-weight:700">Fault: {html.escape(str(fault))}</div>'
            f'<div style="font-size:12px;margin-top:2px">{html.escape(fault_help(str(fault)))}</div></div>')


def _next_joints_html(snap: Snapshot) -> str:
    """The order the next toggle offers (with more than two joints it depends on the
    switching strategy: the adaptive one puts the joint predicted to be wanted first)."""
    sw = snap.switching
    if not sw or len(snap.task_joints) < 3:
        return ""
    order = " → ".join(html.escape(joint_words(j)) for j in sw["next_joints"])
    return (f'<div data-testid="next-joints" style="font-size:12px;color:#495057">next toggle ({html.escape(sw["name"])}):'
            f' {order}</div>')


def status_html(snap: Snapshot, *, dashboard_cost_ms: float | None = None, next_step: str | None = None) -> str:
    """The status panel: attended joint (big), DPCC engaged, mode, what to do now and
    the protocol's progress, task progress, fault (red, explained), input source,
    learning and loop timing."""
    mode = snap.mode.upper()
    mode_badge = _badge(mode, "#fff", "#f08c00" if snap.mode == "dpcc" else "#495057")
    engaged = (_badge("DPCC engaged", "#fff", "#f08c00") if snap.dpcc_engaged
               else _badge("DPCC idle", "#495057", "#e9ecef"))
    running = _badge("running", "#fff", "#2f9e44") if snap.running else _badge("stopped", "#fff", "#868e96")
    auto = ""
    if snap.mode == "tpc" and snap.auto_dpcc_after is not None:
        auto = f'<div style="font-size:12px;color:#868e96">DPCC from circuit {snap.auto_dpcc_after} on (auto)</div>'
    fault = fault_html(snap.fault)
    guide = "" if next_step is None else next_step_html(next_step, snap.plan)
    age = "" if snap.input_age_s is None else f" · last input {snap.input_age_s * 1e3:.0f} ms ago"
    tm = snap.timing
    cost = "" if dashboard_cost_ms is None else f" · dashboard {dashboard_cost_ms:.2f} ms/update"
    rms = ", ".join(f"{j} {v:.4f}" for j, v in zip(snap.task_joints, snap.td_error_rms, strict=True))
    learning = "on" if snap.learner.get("learning", True) else '<b style="color:#e03131">off</b>'
    gam = snap.learner.get("gamma", [])
    gamma = ", ".join(f"{g:.3f}" for g in gam) if len(set(gam)) > 1 else (f"{gam[0]:.3f}" if gam else "-")
    ahead = f" (~{1 / (1 - gam[0]):.0f} steps ahead)" if gam and gam[0] < 1 else ""
    return f"""
<div style="line-height:1.35;font-size:13px;color:#212529">
  <div style="display:flex;justify-content:space-between;align-items:flex-end;gap:8px">
    <div>
      <div style="font-size:11px;letter-spacing:.08em;color:#868e96">ATTENDED JOINT</div>
      <div data-testid="attended" style="font-size:30px;font-weight:700;line-height:1.1">{html.escape(joint_words(snap.attended))}</div>
    </div>
    <div style="text-align:right">{mode_badge}{engaged}<br>{running}</div>
  </div>
  <div style="font-size:11px;color:#868e96;margin-top:6px">SIGNAL {snap.signal:+.2f} · input {html.escape(snap.input_source)}{age}</div>
  {_signal_bar(snap.signal)}
  {_next_joints_html(snap)}
  {fault}
  {guide}
  {auto}
  <div>{html.escape(str(snap.task.get("name", "")))}: {_task_line(snap.task)}</div>
  <div style="font-size:12px;color:#495057;margin-top:6px">learning {learning} · γ {gamma}{ahead} · k {snap.control.get("k", 0):.3f}</div>
  <div style="font-size:12px;color:#495057">RMS TD error (10 s): {rms}</div>
  <div style="font-size:11.5px;color:#868e96;margin-top:4px">loop period {tm.period_mean_ms:.1f} ms · p99 lateness {tm.lateness_p99_ms:.1f} ms
    · overruns {tm.overruns} · step {tm.step_cost_mean_ms:.2f} ms{cost}</div>
</div>"""


def phase_stats(circuits: Sequence[Mapping[str, Any]], phase: str) -> dict[str, float | int | None]:
    """Table I for one phase: circuits; toggles mean/std/min; time mean/std/min; contacts mean.
    (Sample standard deviation; 0 for a single circuit.)"""
    cs = [c for c in circuits if c.get("phase") == phase]
    n = len(cs)
    if not n:
        return {"n": 0, "tog_mean": None, "tog_std": None, "tog_min": None,
                "time_mean": None, "time_std": None, "time_min": None, "contacts_mean": None}

    def mean_std(xs: list[float]) -> tuple[float, float]:
        m = sum(xs) / len(xs)
        s = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
        return m, s

    tog = [float(c["toggles"]) for c in cs]
    tim = [float(c["time_s"]) for c in cs]
    tm, ts = mean_std(tog)
    im, is_ = mean_std(tim)
    return {"n": n, "tog_mean": tm, "tog_std": ts, "tog_min": int(min(tog)),
            "time_mean": im, "time_std": is_, "time_min": min(tim),
            "contacts_mean": sum(float(c.get("contacts", 0)) for c in cs) / n}


def _f(x: float | int | None, nd: int = 1) -> str:
    if x is None:
        return "–"
    return str(x) if isinstance(x, int) else f"{x:.{nd}f}"


def _pm(mean: float | None, std: float | None, best: float | int | None, nd: int) -> str:
    if mean is None:
        return "–"
    return f"{mean:.{nd}f} ± {std:.{nd}f} ({_f(best, nd)})"


def circuits_markdown(circuits: Sequence[Mapping[str, Any]], *, last: int = 6, contacts: bool = True) -> str:
    """Markdown: the Table-I summary per phase and the last few circuits."""
    rows = ["| phase | n | toggles | time (s) |" + (" contacts |" if contacts else ""),
            "|:---|:---:|:---:|:---:|" + (":---:|" if contacts else "")]
    for phase in ("tpc", "dpcc"):
        st = phase_stats(circuits, phase)
        row = (f"| {phase.upper()} | {st['n']} | {_pm(st['tog_mean'], st['tog_std'], st['tog_min'], 1)} "
               f"| {_pm(st['time_mean'], st['time_std'], st['time_min'], 1)} |")
        rows.append(row + (f" {_f(st['contacts_mean'])} |" if contacts else ""))
    out = "\n".join(rows) + "\n\n<small>n circuits; avg ± sd (min / fastest), as in Table I</small>"
    ks = {round(float(c["k"]), 6) for c in circuits if c.get("phase") == "dpcc" and c.get("k") is not None}
    if len(ks) > 1:
        out += ("\n\n<small><b>DPCC circuits ran with different k</b> ("
                + ", ".join(f"{k:.4g}" for k in sorted(ks)) + "): see the k column.</small>")
    if not circuits:
        return out + "\n\nNo circuit finished yet."
    recent = list(circuits)[-last:][::-1]
    lines = ["| circuit | phase | k | toggles | time (s) |" + (" contacts |" if contacts else ""),
             "|:---:|:---:|:---:|:---:|:---:|" + (":---:|" if contacts else "")]
    for c in recent:
        k = f"{float(c['k']):.4g}" if c.get("k") is not None else "–"
        line = (f"| {int(c['index']) + 1} | {str(c['phase']).upper()} | {k} | {int(c['toggles'])} "
                f"| {float(c['time_s']):.1f} |")
        lines.append(line + (f" {int(c.get('contacts', 0))} |" if contacts else ""))
    return out + "\n\n**Last circuits**\n\n" + "\n".join(lines)
