"""Error types of tbsjax.

Bad input is a ``InputError`` (a ``ValueError``) whose one-line message names
the field and the allowed range; a solve that did not reach its end is a
``SimulationError`` that says which limit was hit and what to change.
"""


class InputError(ValueError):
    """A user-supplied value is outside its allowed range.

    The message is one line that starts with the field's name and says what is allowed,
    e.g. ``"rpm: must be > 0 rpm, got -5"``; the command-line programs print it and exit
    with status 2.
    """


class SimulationError(RuntimeError):
    """A solve did not reach the end of the requested horizon.

    Raised by [`tbsjax.simulate`][tbsjax.simulate] (the pure [`tbsjax.solve_cycles`][tbsjax.solve_cycles] never raises
    and reports the status instead). The message says which limit was hit and what to
    change.

    Args:
        message: the one-line explanation.
        status: the solve's status name (``tbsjax.solve.STATUS_NAMES``), e.g.
            ``"max_steps_reached"``.
        steps: accepted steps taken before the solve stopped, when known.

    Attributes:
        status: as given.
        steps: as given.
    """

    def __init__(self, message: str, *, status: str = "failed", steps: int | None = None):
        super().__init__(message)
        self.status = status
        self.steps = steps
