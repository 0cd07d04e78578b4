"""The report of a recorded live session: Table I per phase, the figures, the settings.

``python -m app report SESSION_DIR`` and the dashboard's Report button call
:func:`write_report`. From a session folder (:mod:`app.experiment.recorded`) it
writes into ``out_dir`` (default ``SESSION_DIR/report``):

* ``summary.json``: the document ``experiment`` writes (task, steps, rate, k, gamma,
  ``phases`` with Table I per phase, ``circuits``, ``prediction_nrmse``), and for a
  live session also the settings in force for each circuit (``circuits[i].settings``),
  Table I per phase *and* settings (``by_settings``: a live session may change k
  mid-phase), and the ``settings_timeline``;
* the figures of ``experiment`` (the same code: :func:`app.experiment.figures.make_figures`);
* ``index.html``: one page with the tables and the figures embedded (a single file to
  download or mail), the PNGs beside it too.

Decisions: a circuit's settings are those in force at its first step (a circuit starts
in the tick that ends the one before, so a change made right after that tick, such as
the automatic switch to DPCC, counts for the new circuit); a later change during a
circuit is listed with it (``changed_during``). The summary's ``k`` and ``gamma``
are those at the start of the session. Prediction NRMSE uses the gamma at the start.
"""

from __future__ import annotations

import base64
import html
import json
import time
from pathlib import Path
from typing import Any

from app.control.settings import ControlSettings
from app.core.paths import check_output_dir
from app.experiment.outputs import prediction_accuracy
from app.experiment.recorded import RecordedSession, circuit_settings, read_recorded
from app.experiment.runner import ExperimentConfig, ExperimentResult
from app.learning.settings import LearnerSettings
from app.tasks import load_task
from app.tasks.stats import PHASES, phase_stats, phase_summary

__all__ = ["write_report", "report_summary", "REPORT_FILES"]

REPORT_FILES = ("index.html", "summary.json")
_SHOWN = ("mode", "k", "gamma", "lambda", "alpha", "learning")
"""Settings shown per circuit (the timeline shows every one that changed)."""
_FIGURES = (("fig3b", "Fig. 3b: a training circuit and its ideal outcomes"),
            ("fig3c", "Fig. 3c / 5: a DPCC circuit over a training circuit"),
            ("fig4", "Fig. 4: angles, ideal outcomes and predictions over time"),
            ("circuits_plot", "Toggles and time per circuit"))


def _result(rec: RecordedSession) -> ExperimentResult:
    """The recording as the experiment's result type, so its figure and accuracy code apply.

    Those read the task, the circuits and the learner's gamma; ``config`` carries the task
    name and rate only (the circuit counts are the recorded ones, in ``circuits``).
    """
    start = rec.timeline[0].state if rec.timeline else {}
    gamma = tuple(start.get("gamma") or (0.95,))
    control = ControlSettings(mode=start.get("mode", "tpc"), k=float(start.get("k", 0.1)), rate_hz=rec.rate_hz)
    return ExperimentResult(
        config=ExperimentConfig(task=str(rec.task), rate_hz=rec.rate_hz), task=load_task(str(rec.task)),
        records=[], events=[], circuits=list(rec.circuits), control=control,
        learner=LearnerSettings(gamma=gamma), completed=True)


def _settings_key(s: dict[str, Any]) -> str:
    parts = [f"k={s.get('k')}"]
    if s.get("gamma") is not None:
        parts.append("gamma=" + ",".join(str(g) for g in s["gamma"]))
    return " ".join(parts)


def report_summary(rec: RecordedSession, result: ExperimentResult | None = None) -> dict[str, Any]:
    """The ``summary.json`` document of a recorded session (see the module docstring)."""
    result = result if result is not None else _result(rec)
    circuits: list[dict[str, Any]] = []
    groups: dict[tuple[str, str], list[Any]] = {}
    for c, (s, during) in zip(rec.circuits, circuit_settings(rec), strict=True):
        shown = {k: s.get(k) for k in _SHOWN if k in s}
        circuits.append({"phase": c.phase, "index": c.index, "toggles": c.toggles, "time_s": round(c.time_s, 4),
                         "contacts": c.contacts, "t_start_s": round(c.t_start_s, 4), "settings": shown,
                         "changed_during": during})
        groups.setdefault((c.phase, _settings_key(s)), []).append(c)
    start = rec.timeline[0].state if rec.timeline else {}
    phases = phase_summary(rec.circuits)
    for ph in PHASES:
        phases[ph]["k"] = sorted({cc["settings"].get("k") for cc in circuits
                                  if cc["phase"] == ph and cc["settings"].get("k") is not None})
    t = rec.columns["t_s"]
    return {
        "task": rec.task, "session": rec.folder.name, "source": str(rec.source), "steps": int(len(t)),
        "duration_s": round(float(t[-1] - t[0]), 3) if len(t) else 0.0, "rate_hz": rec.rate_hz,
        "k": start.get("k"), "gamma": start.get("gamma"), "completed": True,
        "phases": phases,
        "by_settings": [{"phase": ph, "settings": key, **phase_stats(cs)} for (ph, key), cs in groups.items()],
        "circuits": circuits,
        "prediction_nrmse": prediction_accuracy(result, rec.columns),
        "settings_timeline": [{"t_s": round(ch.t_s, 4), "step": ch.step, "detail": ch.detail,
                               "changes": ch.changes} for ch in rec.timeline],
    }


def write_report(session_dir: Path, out_dir: Path | None = None) -> Path:
    """Write the report of a recorded session; return the path of its ``index.html``.

    ValueError (one line) if ``session_dir`` is not a readable session or ``out_dir``
    cannot be written; nothing is computed before ``out_dir`` is checked.
    """
    t0 = time.perf_counter()
    session_dir = Path(session_dir)
    out = Path(out_dir) if out_dir is not None else session_dir / "report"
    if not session_dir.is_dir():
        raise ValueError(f"no such session folder: {session_dir}")
    problem = check_output_dir(out)
    if problem:
        raise ValueError(problem)
    rec = read_recorded(session_dir)
    result = _result(rec)
    summary = report_summary(rec, result)
    figures: dict[str, Path] = {}
    if rec.circuits:
        from app.experiment.figures import make_figures

        figures = make_figures(result, rec.columns, out)
    summary["report_time_s"] = round(time.perf_counter() - t0, 3)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    index = out / "index.html"
    index.write_text(_html(summary, figures))
    return index


# -- the page --------------------------------------------------------------------------------
def _f(x: Any, nd: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    if isinstance(x, (list, tuple)):
        return ", ".join(_f(v, 3) for v in x)
    return html.escape(str(x))


def _table(head: list[str], rows: list[list[Any]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _stats_row(name: str, ph: dict[str, Any]) -> list[Any]:
    tg, tm = ph["toggles"], ph["time_s"]
    return [name, ph["circuits"], _f(tg["mean"]), _f(tg["std"]), _f(tg["min"]), _f(tm["mean"], 1),
            _f(tm["std"], 1), _f(tm["min"], 1), _f(ph["contacts"]["mean"])]


_STATS_HEAD = ["phase", "circuits", "toggles mean", "sd", "min", "time mean (s)", "sd", "fastest (s)",
               "wall contacts"]
_CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f0ff}td:first-child,th:first-child{text-align:left}figure{margin:1em 0}
img{max-width:100%;border:1px solid #eee}.note{color:#555}"""


def _html(s: dict[str, Any], figures: dict[str, Path]) -> str:
    phases = [_stats_row(ph.upper(), s["phases"][ph]) + [_f(s["phases"][ph].get("k"))] for ph in PHASES]
    groups = [_stats_row(g["phase"].upper(), g) + [_f(g["settings"])] for g in s["by_settings"]]
    circuits = [[c["index"] + 1, c["phase"].upper(), c["toggles"], _f(c["time_s"], 1), c["contacts"],
                 _f(c["settings"].get("k"), 3), _f(c["settings"].get("gamma")), _f(", ".join(c["changed_during"]))]
                for c in s["circuits"]]
    timeline = [[_f(e["t_s"], 1), e["step"], _f(e["detail"]),
                 _f(", ".join(f"{k}={v}" for k, v in e["changes"].items()))] for e in s["settings_timeline"]]
    acc = s.get("prediction_nrmse", {}).get("end_of_training") or {}
    acc_line = ", ".join(f"{k} {v:.3f}" for k, v in acc.items() if k != "circuit")
    figs = []
    for key, caption in _FIGURES:
        p = figures.get(key)
        if p is None:
            continue
        data = base64.b64encode(p.read_bytes()).decode()
        figs.append(f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
                    f'<figcaption>{html.escape(caption)} (<a href="{p.name}">{p.name}</a>)</figcaption></figure>')
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Session report: {_f(s['session'])}</title><style>{_CSS}</style></head><body>
<h1>Session report: {_f(s['session'])}</h1>
<p>Task <b>{_f(s['task'])}</b>, {s['steps']} steps at {_f(s['rate_hz'], 0)} Hz ({_f(s['duration_s'], 0)} s),
{len(s['circuits'])} circuits completed. k at the start {_f(s['k'], 3)}, gamma {_f(s['gamma'])}.
Report written in {_f(s.get('report_time_s'), 2)} s. Machine-readable: <a href="summary.json">summary.json</a>.</p>
<h2>Table I per phase</h2>{_table(_STATS_HEAD + ['k used'], phases)}
<h2>Per phase and settings</h2>{_table(_STATS_HEAD + ['settings'], groups)}
<p class="note">Prediction NRMSE vs the ideal outcome over the last training circuit: {acc_line or '-'}</p>
<h2>Circuits</h2>{_table(['circuit', 'mode', 'toggles', 'time (s)', 'contacts', 'k', 'gamma',
                            'settings changed during'], circuits)}
<h2>Settings timeline</h2>{_table(['t (s)', 'step', 'event', 'settings'], timeline)}
<h2>Figures</h2>{''.join(figs) or '<p>No completed circuit: no figures.</p>'}
</body></html>
"""
