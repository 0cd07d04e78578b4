"""The simulated user (kept as the import path the rest of the code uses).

The model lives in the package :mod:`app.inputs.user`; see its modules and
``docs/users.md``.
"""

from app.inputs.user import SimulatedUser, UserModelConfig

__all__ = ["SimulatedUser", "UserModelConfig"]
