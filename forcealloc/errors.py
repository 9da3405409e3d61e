"""Exception hierarchy of forcealloc.

Everything forcealloc raises on purpose derives from :class:`ForceAllocError`, so a caller
can catch one type.  Backend exceptions (CVXPY, solvers, CasADi) are always re-raised as one
of these with ``raise ... from`` so the original traceback is kept.

============================  =================================================================
class                          raised when
============================  =================================================================
``ProblemError``              a stance, contact, wrench or option is invalid (also a ValueError)
``MethodNotFound``            an unknown method name is asked for (also a KeyError)
``NotApplicable``             a method cannot treat this stance (e.g. tilted ground for a
                              level-ground method, too few contacts)
``SolverError``               a backend failed or is unavailable
``NoSolutionFound``           ``strict=True`` and the solve did not end ``optimal``; carries the
                              stance and the :class:`~forcealloc.Solution`
============================  =================================================================
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ForceAllocError",
    "ProblemError",
    "MethodNotFound",
    "NotApplicable",
    "SolverError",
    "NoSolutionFound",
]


class ForceAllocError(Exception):
    """Base class of every error forcealloc raises on purpose."""


class ProblemError(ForceAllocError, ValueError):
    """Invalid input: the message says which value is wrong and how to fix it."""


class MethodNotFound(ForceAllocError, KeyError):
    """Unknown method (or solver) name; the message lists the known ones."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class NotApplicable(ForceAllocError):
    """The method cannot treat this stance (tilted normals, too few contacts, ...)."""


class SolverError(ForceAllocError):
    """A backend solver failed, raised, or is not installed."""


class NoSolutionFound(ForceAllocError):
    """Raised by ``solve(..., strict=True)`` when the status is not ``optimal``.

    Attributes
    ----------
    stance:
        The :class:`~forcealloc.Stance` that was solved.
    solution:
        The :class:`~forcealloc.Solution` that was returned by the non-strict solve.
    """

    def __init__(self, message: str, *, stance: Any = None, solution: Any = None):
        super().__init__(message)
        self.stance = stance
        self.solution = solution
