"""``forcealloc.codegen``: C source of a CasADi method for a fixed number of contacts.

The method's CasADi statement — the same variables, σ-scaling, constraint rows and
objective as :func:`forcealloc.solve` — is wrapped in one CasADi ``Function`` of plain
arrays (positions, contact frames, μ, normal bounds, load, previous forces, torque maps)
whose solver has a code generator (CasADi's ``qrqp`` for QPs, ``sqpmethod`` over ``qrqp`` for
NLPs), and written by ``casadi.CodeGenerator`` with an entry point
``int <name>_solve(const double* positions, ..., double* forces, double* kkt)``.  The file
compiles alone (``cc -O2 -shared -fPIC <name>.c -o lib<name>.so -lm``); it depends on nothing
but the C library.  See ``docs/conventions.md`` ("Generated C code") for the argument layout.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from . import _args
from .errors import NotApplicable, ProblemError
from .registry import get_method, method_names

__all__ = ["codegen"]


#: The most contacts :func:`codegen` writes a function for (a legged robot has 2–8 feet; a
#: surface contact a few corners each).
MAX_CONTACTS = 64


def codegen(method: str, contacts: int = 4, directory: str | Path = ".", *, name: str | None = None,
            **options: Any) -> Path:
    """Write C code of ``method`` for ``contacts`` free contacts into ``directory``.

    Parameters
    ----------
    method:
        A registered method with a code generator (``balance_qp``, ``smooth_cone``,
        ``min_torque``).
    contacts:
        Number of contacts (all free; torque limits are not part of the generated problem).
    directory:
        Where ``<name>.c`` and ``<name>.h`` go (created if missing).
    name:
        C identifier of the function (default ``forcealloc_<method>_<contacts>``).
    **options:
        The method's options (e.g. ``alpha``, ``S`` for ``balance_qp``; ``epsilon`` for
        ``smooth_cone``), fixed in the generated code.

    Returns
    -------
    Path
        The C source file.
    """
    spec = get_method(method)
    if spec.codegen is None:
        able = [m for m in method_names() if get_method(m).codegen is not None]
        raise NotApplicable(f"method {spec.name!r} has no C code generator (its solver is not a "
                            f"CasADi one); methods with one: {', '.join(able)}")
    contacts = _args.integer(contacts, "contacts", "codegen", lo=1)
    if contacts > MAX_CONTACTS:
        raise ProblemError(f"codegen: contacts must be at most {MAX_CONTACTS} (the generated dense "
                           f"problem grows with its square and its build for minutes), got {contacts}")
    if not isinstance(directory, (str, Path)):
        raise ProblemError(f"codegen: directory must be a path, got {type(directory).__name__}")
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ProblemError(f"codegen: {directory} exists and is not a directory; pass a directory")
    if name is not None and not (isinstance(name, str) and re.fullmatch(r"[A-Za-z_]\w*", name)):
        raise ProblemError(f"codegen: name must be a C identifier (letters, digits, _), got {name!r}")
    spec.check_options(options)
    if "solver_options" in options:
        raise ProblemError("codegen: solver_options are not used by the generated code (its solver "
                           "is CasADi's qrqp / sqpmethod with fixed settings); drop the option")
    try:
        return Path(spec.codegen(contacts, directory, name, dict(options)))
    except OSError as exc:
        raise ProblemError(f"codegen: cannot write into {directory}: {exc}") from None
