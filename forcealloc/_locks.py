"""Process-wide locks around the parts of forcealloc's solvers that are not safe to use from
several threads at once (docs/threads.md states the contract).

* :data:`CASADI` — every call of a CasADi *solver* (``conic`` / ``nlpsol`` and the maps built
  on them) and every build of one.  CasADi releases the GIL while a Function runs, and what
  it drives keeps state a second thread must not see: IPOPT's MUMPS has process-wide state,
  a solver's ``stats()`` describe the last call of a memory, and qpOASES and OSQP instances
  are re-used by the next call.  Eight threads calling ``smooth_cone`` at once ended the
  process (SIGSEGV / ``free(): invalid pointer``) before this lock.  CasADi's own symbolic
  expressions are thread-safe in the wheels (built with
  ``CASADI_WITH_THREADSAFE_SYMBOLICS``) and are not locked.  Re-entrant: a locked entry point
  may call another.
* :data:`STDOUT` — held while file descriptor 1 and ``sys.stdout`` are pointed at /dev/null
  for a library's licence banner (qpOASES at each instance, HiGHS once per process), so two
  such windows never interleave and leave the process's output swapped.
"""

from __future__ import annotations

import functools
import threading
from typing import Callable, TypeVar

__all__ = ["CASADI", "STDOUT", "casadi_locked"]

CASADI = threading.RLock()
STDOUT = threading.RLock()

F = TypeVar("F", bound=Callable)


def casadi_locked(fn: F) -> F:
    """``fn`` with :data:`CASADI` held for the whole call."""
    @functools.wraps(fn)
    def locked(*args, **kwargs):
        with CASADI:
            return fn(*args, **kwargs)
    return locked  # type: ignore[return-value]
