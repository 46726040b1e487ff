"""numba's ``njit``, applied when the process first calls a compiled function: a process that
calls none (``--print-scenario``, a refusal of bad input, a page) never imports numba, a
quarter of a second.

A function decorated with `njit` is a `Kernel` until then. At the first call of any, every
kernel defined so far becomes numba's dispatcher of it, in each module that holds it by name
(its own, and those that imported it), because numba compiles a kernel against the functions
its module's globals name. Kernels defined later are numba's at once. The compiled code and
its cache are numba's own, as if ``numba.njit`` had decorated each function.
"""

from __future__ import annotations

import functools
import sys

_WAITING: list = []  # the kernels that are not numba's yet
_numba = None  # the numba module, once a kernel has been called


def njit(function=None, **options):
    """``numba.njit(**options)`` of ``function``, made when the process first calls a kernel;
    used as ``@njit(cache=True)`` or ``@njit``."""
    def decorate(function):
        if _numba is not None:
            return _numba.njit(**options)(function)
        kernel = Kernel(function, options)
        _WAITING.append(kernel)
        return kernel
    return decorate if function is None else decorate(function)


class Kernel:
    """A function that is numba's ``njit(**options)`` of it from the first call of any
    kernel; ``py_func`` is the Python function, as numba's dispatcher has it."""

    def __init__(self, function, options: dict):
        self.py_func, self.options, self.dispatcher = function, options, None
        functools.update_wrapper(self, function)

    def __call__(self, *args):
        if self.dispatcher is None:
            compile_all()
        return self.dispatcher(*args)

    def __getattr__(self, name: str):
        """numba's dispatcher's attributes (``signatures``, ``inspect_types`` ...)."""
        if name.startswith("__") or name in ("py_func", "options", "dispatcher"):
            raise AttributeError(name)
        if self.dispatcher is None:
            compile_all()
        return getattr(self.dispatcher, name)


def compile_all() -> None:
    """Every waiting kernel made numba's dispatcher, and put in its place in every module
    (numba compiles lazily: nothing is compiled or loaded from the cache here)."""
    global _numba
    import numba
    _numba = numba
    while _WAITING:
        kernel = _WAITING.pop()
        kernel.dispatcher = numba.njit(**kernel.options)(kernel.py_func)
    for module in list(sys.modules.values()):
        names = getattr(module, "__dict__", None)
        if not isinstance(names, dict):
            continue
        for name, value in list(names.items()):
            if type(value) is Kernel and value.dispatcher is not None:
                names[name] = value.dispatcher
