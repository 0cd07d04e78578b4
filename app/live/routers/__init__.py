"""One small router per resource of the HTTP API (all mounted under ``/api``)."""

from app.live.routers import backend, emg, fault, health, learner, metrics, recording, session, settings, state, tasks, user_input

ROUTERS = (health.router, state.router, metrics.router, settings.router, user_input.router, tasks.router,
           learner.router, fault.router, recording.router, backend.router, emg.router, session.router)

__all__ = ["ROUTERS"]
