"""The old home of :mod:`maniskill_tooluse.motion`, kept because the plans pickled in committed study parts
(``reports/*/.partial``) name this module."""
from ..motion import EVENTS, FRAMES, TimedTrajectory  # noqa: F401
