"""Heavy optional libraries imported on first use, not when a module naming them is imported.

``import forcealloc`` and ``forcealloc methods`` must not pay for CVXPY (≈ 0.7 s, and ≈ 2 s
more where jax is installed, see :func:`import_cvxpy`): the method modules register
themselves on import, and most of them only need CVXPY when a problem is built.
``cp = lazy_module("cvxpy")`` gives a stand-in whose first attribute access imports the
real module (thread-safe: :func:`importlib.import_module` holds the module's import lock,
and every thread then reads the same module object).
"""

from __future__ import annotations

import importlib
import sys
import threading
from types import ModuleType
from typing import Any, Callable

__all__ = ["lazy_module", "import_cvxpy"]


class _LazyModule:
    """Stands for the module ``name``; imports it (with ``importer``) on first attribute use."""

    __slots__ = ("_name", "_importer", "_module")

    def __init__(self, name: str, importer: Callable[[], ModuleType]):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_importer", importer)
        object.__setattr__(self, "_module", None)

    def _load(self) -> ModuleType:
        module = self._module
        if module is None:
            module = self._importer()
            object.__setattr__(self, "_module", module)
        return module

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._load(), attr)

    def __setattr__(self, attr: str, value: Any) -> None:
        raise AttributeError(f"{self._name} is read through a lazy stand-in; set attributes on "
                             f"the module itself (import {self._name})")

    def __dir__(self) -> list[str]:
        return dir(self._load())

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<lazy module {self._name!r} ({state})>"


def lazy_module(name: str) -> Any:
    """A stand-in for ``import name`` that imports on first attribute access."""
    importer = import_cvxpy if name == "cvxpy" else (lambda: importlib.import_module(name))
    return _LazyModule(name, importer)


class _RefuseJax:
    """A meta-path finder that refuses ``jax`` to one thread (see :func:`import_cvxpy`)."""

    def __init__(self, thread: int):
        self.thread = thread

    def find_spec(self, name, path=None, target=None):
        if (name == "jax" or name.startswith("jax.")) and threading.get_ident() == self.thread:
            raise ModuleNotFoundError(f"{name} is not imported while CVXPY probes its solvers "
                                      "(mpax is not installed)", name=name)
        return None


_CVXPY_LOCK = threading.Lock()


def import_cvxpy() -> ModuleType:
    """``import cvxpy``, without the jax import CVXPY's solver probe makes for nothing.

    ``import cvxpy`` asks every solver interface whether it is installed; the MPAX one imports
    jax first (≈ 1.5 s of a 2.2 s import here; jax is in our ``[dev]`` extra for
    ``forcealloc.jax``) and only then finds mpax missing.  Where mpax is not installed that
    answer is known, so jax is refused — to the importing thread only, for the duration of
    the import; CVXPY's list of installed solvers is the same, and jax stays importable.
    """
    import importlib.util

    with _CVXPY_LOCK:
        if "cvxpy" in sys.modules or "jax" in sys.modules or importlib.util.find_spec("mpax"):
            return importlib.import_module("cvxpy")
        finder = _RefuseJax(threading.get_ident())
        sys.meta_path.insert(0, finder)
        try:
            return importlib.import_module("cvxpy")
        finally:
            sys.meta_path.remove(finder)
