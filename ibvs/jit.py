"""numba's ``njit``, applied when the process first calls a compiled function: a process that
calls none (``--print-scenario``, a refusal of a scenario's bad input, a page) never imports
numba, a quarter of a second.

A function decorated with `njit` is a `Kernel` until then. At the first call of any, every
kernel defined so far becomes numba's dispatcher of it, in each module that holds it by name
(its own, and those that imported it), because numba compiles a kernel against the functions
its module's globals name. Kernels defined later are numba's at once. A kernel that a module
still holds (one imported by another thread during the switch) is typed by numba as its
dispatcher. The compiled code and its cache are numba's own, as if ``numba.njit`` had decorated
each function; a kernel pickles by name, as a function does.
"""

from __future__ import annotations

import functools
import importlib
import sys
import threading

_WAITING: list = []  # the kernels that are not numba's yet
_numba = None  # the numba module, once a kernel has been called
_SWITCHING = threading.Lock()  # two threads' first calls: one switch, the other waits for it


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
        return self.numbas()(*args)

    def __getattr__(self, name: str):
        """numba's dispatcher's public attributes (``signatures``, ``inspect_types`` ...);
        a probe of a private one (pytest's, a library's) is not a reason to import numba."""
        if name.startswith("_") or name in ("py_func", "options", "dispatcher"):
            raise AttributeError(name)
        return getattr(self.numbas(), name)

    @property
    def _numba_type_(self):
        """numba's type of this kernel: its dispatcher's (numba asks only once imported)."""
        return self.numbas()._numba_type_

    def __reduce__(self):
        """Pickled by name, as a function is (a Dask task that names a kernel)."""
        return named, (self.py_func.__module__, self.py_func.__qualname__)

    def numbas(self):
        """numba's dispatcher of this kernel, made now if need be."""
        if self.dispatcher is None:
            compile_all()
        return self.dispatcher


def named(module: str, qualname: str):
    """The kernel (or numba's dispatcher) ``qualname`` of ``module``."""
    value = importlib.import_module(module)
    for name in qualname.split("."):
        value = getattr(value, name)
    return value


def compile_all() -> None:
    """Every waiting kernel made numba's dispatcher, and put in its place in every module
    (numba compiles lazily: nothing is compiled or loaded from the cache here)."""
    global _numba
    with _SWITCHING:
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
