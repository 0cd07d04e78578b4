"""Learner checkpoints: weights, traces, feature state and settings, written atomically.

A checkpoint is a ``.npz`` file (numpy's own format, no pickle) written to a
temporary file in the same folder, fsynced and renamed over the target, then
the folder is fsynced: a crash leaves either the old or the new checkpoint,
never a torn one. Loading checks a format version and that the shapes, joints
and feature configuration match the session; anything else is refused with a
clear message and the file is left in place.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app.learning.gvf import TrueOnlineTD
from app.control.switching_names import check_switching
from app.session.switch_hook import SwitchHook

if TYPE_CHECKING:
    from app.session.session import Session

__all__ = ["save_checkpoint", "load_checkpoint", "CheckpointError", "FORMAT_VERSION"]

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used with this session (corrupt or incompatible)."""


def _meta(session: Session) -> dict[str, Any]:
    cfg = session.features.config
    return {
        "format": FORMAT_VERSION,
        "joints": list(session.joints),
        "lo_rad": session.task.lo_rad.tolist(),
        "hi_rad": session.task.hi_rad.tolist(),
        "features": {"n_tilings": cfg.n_tilings, "memory_size": cfg.memory_size, "width": cfg.width,
                     "trace_decay": cfg.trace_decay, "seed": cfg.seed},
        "learner": session.learner_settings.to_dict(),
        "task": session.task.name,
        "step": session.step_index,
        # Which strategies made the learned arrays (``switch_*``, ``assist_*``): a resume
        # restores the switching strategy with its predictions (see load_checkpoint).
        "switching": session.switching.name,
        "assist": session.assist.selection.to_dict(),
    }


def save_checkpoint(session: Session, path: str | Path) -> Path:
    """Write the session's learner to ``path`` atomically; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = session.td.state_dict()
    traces = session.features.traces
    arrays: dict[str, np.ndarray] = {
        **{f"td_{k}": v for k, v in state.items()},
        "feature_traces": np.full(len(session.joints), np.nan) if traces is None else traces,
        "prev_active": np.array([], dtype=np.int64) if session._prev_active is None else session._prev_active,
        "meta": np.frombuffer(json.dumps(_meta(session)).encode(), dtype=np.uint8),
    }
    # The assistance learner (GVF bank and confidence terms), when the session has one.
    arrays.update(session.assist.state_dict())
    # The usage predictions of adaptive switching, when the session has them.
    arrays.update(session.switching.state_dict())
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)  # type: ignore[arg-type]  # mypy matches **arrays against allow_pickle
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)
    return path


def load_checkpoint(session: Session, path: str | Path) -> dict[str, Any]:
    """Restore a checkpoint into ``session``; CheckpointError (nothing changed) if unusable."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(bytes(data["meta"]).decode())
    except FileNotFoundError:
        raise CheckpointError(f"no checkpoint at {path}") from None
    except Exception as e:  # zip, npy or JSON damage: all mean "corrupt"
        raise CheckpointError(f"checkpoint {path} is corrupt ({type(e).__name__}: {e}); left in place") from None
    if meta.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format {meta.get('format')!r}, expected {FORMAT_VERSION}")
    mine = _meta(session)
    for key in ("joints", "lo_rad", "hi_rad", "features"):
        if meta.get(key) != mine[key]:
            raise CheckpointError(
                f"checkpoint {path} does not fit this session: {key} is {meta.get(key)!r}, session has {mine[key]!r}"
            )
    state = {k[3:]: v for k, v in data.items() if k.startswith("td_")}
    if state["w"].shape != session.td.w.shape or state["e"].shape != session.td.w.shape:
        raise CheckpointError(f"checkpoint {path}: weight shape {state['w'].shape} != {session.td.w.shape}")
    if not (np.isfinite(state["w"]).all() and np.isfinite(state["e"]).all()):
        raise CheckpointError(f"checkpoint {path} holds non-finite weights")
    from app.learning.settings import LearnerSettings

    try:
        learner = LearnerSettings(
            gamma=tuple(meta["learner"]["gamma"]), lambda_=meta["learner"]["lambda_"],
            alpha=meta["learner"]["alpha"], learning=meta["learner"]["learning"],
        )
    except (KeyError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: bad learner settings ({e})") from None
    # Everything is checked before anything of the session changes.
    tr = np.asarray(data.get("feature_traces", np.zeros(0)), dtype=np.float64)
    if tr.shape != (len(session.joints),):
        raise CheckpointError(f"checkpoint {path}: feature traces of shape {tr.shape} for "
                              f"{len(session.joints)} joints")
    pa = np.asarray(data.get("prev_active", np.zeros(0)))
    n_features = session.features.n_features
    if pa.size and (pa.ndim != 1 or pa.dtype.kind not in "iu" or int(pa.min()) < 0
                    or int(pa.max()) >= n_features or np.unique(pa).size != pa.size):
        raise CheckpointError(f"checkpoint {path}: previous features are not distinct indices in "
                              f"[0, {n_features})")
    try:
        # The learner's own checks (shapes, gamma, lambda, alpha) on a scratch copy first.
        scratch = TrueOnlineTD(session.td.n_features, session.td.n_gvfs, 0.1, 0.0, 0.0, backend="numpy")
        scratch.load_state_dict(state)
    except (KeyError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: learner state does not fit ({e})") from None
    try:
        assist_state = session.assist.prepare_load(data)
    except ValueError as e:
        raise CheckpointError(f"checkpoint {path}: assistance learner does not fit ({e})") from None
    # The switching strategy that learned the ``switch_*`` arrays comes back with them (a
    # live PATCH may have chosen it after the service started with another).
    switching = str(meta.get("switching", session.switching.name))
    sw_state = {k[len("switch_"):]: v for k, v in data.items() if k.startswith("switch_")}
    try:
        check_switching(switching)
    except ValueError as e:
        raise CheckpointError(f"checkpoint {path}: {e}") from None
    if sw_state and "prev_state" not in sw_state:
        # Saved before the usage learner had its own state (it learned on the session's
        # features, another feature space): its weights cannot be carried over. Everything
        # else loads; the strategy is restored and its predictions start afresh (meta says so).
        data = {k: v for k, v in data.items() if not k.startswith("switch_")}
        sw_state = {}
        meta["switching_reset"] = ("usage predictions saved by an earlier version (on the session's features) "
                                   "do not fit the usage learner's own state: they start afresh")
    if sw_state and switching != "fixed":
        try:
            # The strategy's own checks (shapes of its learner) on a scratch hook first.
            SwitchHook(switching, session.task.lo_rad, session.task.hi_rad, alpha=0.1, lam=0.0,
                       rate_hz=session.control.rate_hz).load_state_dict(data)
            # An all-NaN v_old is the "never stepped" mark (gvf.py), not damage.
            bad = sorted(k for k, v in sw_state.items() if np.asarray(v).dtype.kind == "f"
                         and not np.isfinite(v).all() and not (k == "v_old" and np.isnan(v).all()))
            if bad:
                raise ValueError(f"non-finite values in {bad}")
        except (KeyError, ValueError) as e:
            raise CheckpointError(f"checkpoint {path}: switching predictions do not fit ({e})") from None
    session.set_learner(learner)
    session.td.load_state_dict(state)
    if switching != "fixed" and (sw_state or "switching_reset" in meta):
        session.set_switching(switching)
    session.switching.load_state_dict(data)
    session.assist.finish_load(assist_state)
    session.features.traces = None if np.isnan(tr).any() else tr
    session._prev_active = None if pa.size == 0 else pa.astype(np.int64)
    return meta
