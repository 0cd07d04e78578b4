"""The simulated user: a person doing a task with toggling proportional control.

``profile`` (parameters, named profiles, populations), ``view`` (what the user
may know of the task), ``planners`` (where to go next), ``motor`` (belief, gain,
noise), ``model`` (the person: :class:`SimulatedUser`), ``options`` (the
command-line options shared by the subcommands). Overview: ``docs/users.md``.
"""

from app.inputs.user.model import SimulatedUser
from app.inputs.user.profile import (
    USERS_DIR,
    UserModelConfig,
    apply_user_params,
    available_profiles,
    draw_population,
    load_user_profile,
    param_ranges,
)
from app.inputs.user.view import MazeView, TaskView, WaypointView, view_of

__all__ = ["SimulatedUser", "UserModelConfig", "USERS_DIR", "apply_user_params", "available_profiles",
           "draw_population", "load_user_profile", "param_ranges", "MazeView", "WaypointView", "TaskView",
           "view_of"]
