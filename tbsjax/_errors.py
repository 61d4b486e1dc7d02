"""Error types of tbsjax.

Bad input is a ``InputError`` (a ``ValueError``) whose one-line message names
the field and the allowed range; a solve that did not reach its end is a
``SimulationError`` that says which limit was hit and what to change.
"""


class InputError(ValueError):
    """A user-supplied value is outside its allowed range (message names the field)."""


class SimulationError(RuntimeError):
    """The ODE solve did not reach the end of the requested horizon."""

    def __init__(self, message: str, *, status: str = "failed", steps: int | None = None):
        super().__init__(message)
        self.status = status
        self.steps = steps
