"""The planner's user-facing error."""


class PlanningError(RuntimeError):
    """No plan could be made (a user-facing error: the message says why)."""
