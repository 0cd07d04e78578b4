"""Request and response bodies of the HTTP API (``...Update`` in, ``...Read`` out).

Request models are strict: JSON ``true`` is not the number 1, ``"0.5"`` is not a
float, and NaN/inf are refused, so a typo in a client cannot move the arm.
Settings bodies are :class:`app.live.settings.SettingsUpdate` (the one validated
settings path shared with the dashboard) and are not repeated here.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.live.emg_calibration import EMG_CALIBRATION_FIELDS, EmgPhase
from app.live.input_arbiter import ExternalSource

__all__ = [
    "ExternalSource", "HealthRead", "InputUpdate", "InputMessage", "InputRead", "TaskUpdate", "TaskRead",
    "TaskListRead", "RunningRead", "CircuitsRead", "CheckpointSave", "CheckpointLoad", "CheckpointRead",
    "FaultRead", "RecordingRead", "SessionStart", "SessionRead", "ReportRead", "HistoryRead", "MetricsRead", "ProcessRead", "LearnerStatsRead",
]


_STRICT = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


class HealthRead(BaseModel):
    status: Literal["ok"]
    step: int
    t_s: float
    fault: str | None
    viser_port: int | None
    """Port of the viser dashboard (None: not running)."""
    rate_hz: float


class InputUpdate(BaseModel):
    """One external input sample (the deadman drops it after ``input_timeout_s``)."""

    model_config = _STRICT

    signal: float = Field(ge=-1.0, le=1.0, description="user signal in [-1, 1]: the attended joint's speed")
    toggle: bool = Field(False, description="switch the attended joint")
    source: ExternalSource = Field("api", description="who sends it; must be the selected input_source")


class InputMessage(BaseModel):
    """One message of ``/api/ws/input`` (``{"type": "ping"}`` is a heartbeat instead)."""

    model_config = _STRICT

    type: Literal["input"] = "input"
    signal: float = Field(ge=-1.0, le=1.0)
    toggle: bool = False


class InputRead(BaseModel):
    accepted: bool
    input_source: str


class TaskUpdate(BaseModel):
    model_config = _STRICT

    name: str = Field(description="a built-in layout name (GET /api/tasks)", max_length=200)


class TaskRead(BaseModel):
    name: str
    kind: str
    joints: list[str]
    running: bool
    mode: str
    layout: dict[str, Any]
    """Geometry in joint space (for drawing)."""
    progress: dict[str, Any]


class TaskListRead(BaseModel):
    layouts: list[str]
    current: str


class RunningRead(BaseModel):
    running: bool


class CircuitsRead(BaseModel):
    circuits: list[dict[str, Any]]
    phases: dict[str, Any]
    """Table-I summary per phase (tpc, dpcc): toggles, time_s, contacts."""


class CheckpointSave(BaseModel):
    model_config = _STRICT

    path: str | None = Field(None, max_length=1000,
                             description="file name inside the checkpoint folder (default: <task>-<time>.npz)")


class CheckpointLoad(BaseModel):
    model_config = _STRICT

    path: str = Field(max_length=1000, description="file name inside the checkpoint folder")


class CheckpointRead(BaseModel):
    path: str
    """Relative to the checkpoint folder (what /api/learner/load takes)."""
    file: str
    """Absolute path on the server."""


class FaultRead(BaseModel):
    fault: str | None


class FaultInject(BaseModel):
    """A fault for the simulated arm to show (``stuck:<joint>`` names a joint)."""

    model_config = _STRICT

    fault: str = Field(description="disconnect | stuck:<joint> | nan | noise | latency | stale | out_of_range",
                       max_length=64)


class InjectedRead(BaseModel):
    injected: list[str]
    """Faults the simulated arm is showing now."""
    fault: str | None
    """The session's latched fault, if any."""


class RecordingRead(BaseModel):
    enabled: bool
    folder: str | None
    rows: int
    dropped: int


class HistoryRead(BaseModel):
    """Per-step arrays of the last ``seconds`` (oldest first); per-joint series keyed by joint."""

    joints: list[str]
    steps: int
    t_s: list[float | None]
    signal: list[float | None]
    attended: list[int]
    toggle: list[bool]
    dpcc_engaged: list[bool]
    angles_rad: dict[str, list[float | None]]
    prediction_rad: dict[str, list[float | None]]
    td_error: dict[str, list[float | None]]


class ProcessRead(BaseModel):
    rss_bytes: int
    max_rss_bytes: int
    cpu_time_s: float
    cpu_user_s: float
    cpu_system_s: float
    threads: int
    uptime_s: float


class LearnerStatsRead(BaseModel):
    joints: list[str]
    td_error: list[float | None]
    td_error_rms: list[float | None]
    weight_norm: list[float | None]
    """L2 norm of each GVF's weight vector."""
    settings: dict[str, Any]


class MetricsRead(BaseModel):
    timing: dict[str, Any]
    circuits: dict[str, Any]
    learner: LearnerStatsRead
    recording: RecordingRead
    process: ProcessRead


class BackendUpdate(BaseModel):
    """Switch the arm backend (``sim``, ``brachioplexus``, ``dynamixel``) and arm model."""

    model_config = _STRICT

    backend: str = Field(max_length=64)
    arm: str | None = Field(None, max_length=200, description="an arm under arm_models/ (default: the current one)")
    options: dict[str, str | int | float | bool] = Field(
        default_factory=dict, description="backend options (docs/hardware.md), e.g. {\"port\": \"/dev/ttyUSB0\"}")


class BackendRead(BaseModel):
    backend: str
    arm: str
    options: dict[str, Any]
    joints: list[str]
    known: list[str]
    stats: dict[str, Any]
    fault: str | None


def _emg_field(name: str, *default: Any) -> Any:
    return Field(*default, **EMG_CALIBRATION_FIELDS[name].pydantic())


class EmgCalibrate(BaseModel):
    """Record one phase of the EMG calibration."""

    model_config = _STRICT

    phase: EmgPhase = _emg_field("phase")
    seconds: float = _emg_field("seconds", 3.0)


class SessionStart(BaseModel):
    """A clinician's session: who, which task, and the protocol (training, then assisted)."""

    model_config = _STRICT

    participant: str = Field(max_length=64, description="folder-safe name: letters, digits, - _ .")
    session: str = Field(max_length=64, description="folder-safe name: letters, digits, - _ .")
    task: str = Field(max_length=200, description="a built-in layout name (GET /api/tasks)")
    train_circuits: int = Field(ge=0, le=500, description="TPC training circuits first (the paper: 30)")
    assisted_circuits: int = Field(ge=0, le=500, description="then DPCC circuits (the paper: 53)")


class SessionRead(BaseModel):
    plan: dict[str, Any] | None
    """participant, session, task, protocol, state (ready | running | paused | done | stopped),
    circuits_done, phase (training | assisted | finished), progress ("training: circuit 2 of 30"),
    folder (the recording)."""
    next_step: str
    """What the person should do now (from the task's progress, never from the predictions)."""
    fault: str | None
    fault_help: str | None
    """What the fault means and how to clear it (None: no fault)."""
    presets: dict[str, dict[str, int]]
    report: str | None
    """URL of the last report's index.html (None: none written yet)."""


class ReportRead(BaseModel):
    url: str
    """Where the report's index.html is served (GET)."""
    path: str
    """index.html on the server."""
    seconds: float
    """How long writing it took."""
