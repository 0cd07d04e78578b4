"""Re-export of :mod:`app.core.clock` (the clocks live in the base layer, so arm
backends can use them without importing the session layer)."""

from app.core.clock import Clock, RealClock, SimClock

__all__ = ["Clock", "SimClock", "RealClock"]
