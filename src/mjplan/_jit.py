"""Compiled kernels, compiled when first called: ``import mjplan`` does not import numba.

numba takes a third of a second to import, more than the rest of mjplan, and most
commands (``mjplan keys``, a bad-input error) never run a kernel. :func:`njit` marks a
function for compilation; the first call to any marked function imports numba, wraps every
marked function in a numba dispatcher (each compiles on its first call, from the on-disk
cache when there is one) and rebinds the module globals that name them, so compiled code
calling compiled code resolves each name to a dispatcher and Python callers stop going
through the wrapper.
"""

from __future__ import annotations

import functools
import gc
import hashlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_MARKED: list[_Lazy] = []


class _Lazy:
    """A function to be compiled with ``numba.njit(cache=True)`` on its first call."""

    def __init__(self, func: Callable[..., Any]) -> None:
        self.py_func = func
        self.dispatcher: Callable[..., Any] | None = None
        functools.update_wrapper(self, func)
        _MARKED.append(self)

    def __call__(self, *args: Any) -> Any:
        if self.dispatcher is None:
            # numba's first load makes about 100,000 objects that live as long as the
            # process; allocated with the collector on, they start collections of the whole
            # heap (tens of ms) that free next to nothing
            enabled = gc.isenabled()
            gc.disable()
            try:
                _compile_marked()
                if self.dispatcher is not None:
                    return self.dispatcher(*args)  # the first call loads numba's registries
            finally:
                if enabled:
                    gc.enable()
        dispatcher = self.dispatcher
        if dispatcher is None:  # pragma: no cover - _compile_marked sets every one
            raise RuntimeError(f"{self.py_func.__name__} was not compiled")
        return dispatcher(*args)


def _compile_marked() -> None:
    from numba import njit as numba_njit  # the expensive import, once

    digest = _kernel_sources_digest()
    for lazy in _MARKED:
        if lazy.dispatcher is None:
            lazy.dispatcher = numba_njit(cache=True)(lazy.py_func)
            _stamp_with_kernel_sources(lazy.dispatcher, digest)
            _load_without_refresh(lazy.dispatcher)
    for name, module in list(sys.modules.items()):
        if name == "mjplan" or name.startswith("mjplan."):
            for key, value in list(vars(module).items()):
                if isinstance(value, _Lazy) and value.dispatcher is not None:
                    setattr(module, key, value.dispatcher)


@functools.cache
def _kernel_sources_digest() -> str:
    """SHA-256 of every mjplan module that defines compiled kernels, read from disk once."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        data = path.read_bytes()
        if b"@njit" in data:
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + data)
    return h.hexdigest()


def _stamp_with_kernel_sources(dispatcher: Any, digest: str) -> None:
    """Make ``dispatcher``'s cache entries stale when any kernel module changes.

    numba keys a function's cache by its own file's modification time and size only, but
    a kernel's machine code holds the kernels it calls, compiled in: after an edit of
    ``dense.py`` (or a ``git pull`` that changes it and not ``nominal.py``), the nominal's
    filter ran the old Cholesky factor from the cache (a factor scaled by 1.001 there left
    every planned sample the same). The index's stamp here also holds the digest of every
    kernel module, so a change to any of them compiles every kernel again.
    """
    cache_file: Any = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    if cache_file is None or stamp is None:  # pragma: no cover - another numba's cache
        return
    cache_file._source_stamp = (stamp, digest)


def njit(func: F) -> F:
    """Mark ``func`` for compilation by numba (``nopython``, cached) at its first call."""
    return _Lazy(func)  # type: ignore[return-value]


def _load_without_refresh(dispatcher: Any) -> None:
    """Load ``dispatcher``'s cached machine code without refreshing numba's target context.

    numba's cache refreshes the whole target context before each load: it imports every
    implementation numba has (its linear algebra with SciPy's, random numbers, typed
    containers...) and scans the installed packages' entry points, 0.3-0.4 s of a fresh
    process, none of which code already compiled calls. What it does need is numba's
    runtime (the reference counting its arrays use), initialized here. A compile (a
    signature not in the cache) refreshes the context itself, as every numba compile does.
    Where numba's cache is not shaped as this expects, its own load stays.
    """
    cache: Any = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "_load_overload", None)
    guard = getattr(cache, "_guard_against_spurious_io_errors", None)
    if load is None or guard is None:  # pragma: no cover - another numba's cache
        return
    from numba.core.runtime import rtsys

    _rebuild_environments_without_imports()

    def load_overload(sig: Any, target_context: Any) -> Any:
        rtsys.initialize(target_context)
        with guard():
            return load(sig, target_context)
        return None  # the guard swallowed an I/O error: compile instead

    cache.load_overload = load_overload


def _rebuild_environments_without_imports() -> None:
    """Unpickle the cached kernels' environments without importing numba's own modules.

    Each compiled function has an environment, pickled in the cache with the name of the
    module it was compiled in, and numba's unpickler imports that module to hold its
    globals. Only object-mode code reads them (``numba.core.pylowering``); the nopython
    implementations inside the kernels come from numba's array and ufunc modules
    (``numba.np.arrayobj``, ``numba.np.npyimpl`` and the 20 modules they import), 0.05 s of
    a fresh process that no kernel uses. An environment of a numba module not yet loaded
    gets an empty namespace instead; mjplan's own modules are imported as before, and a
    compile (which refreshes the target context) imports numba's anyway.
    """
    from numba.core import environment

    rebuild = environment._rebuild_env
    if getattr(rebuild, "_mjplan", False):
        return
    if not callable(getattr(environment, "lookup_environment", None)):  # pragma: no cover
        return  # another numba's environments: its own unpickler stays

    def rebuild_env(modname: Any, consts: Any, env_name: Any) -> Any:
        env = environment.lookup_environment(env_name)
        if env is not None:
            return env
        if not isinstance(modname, str) or not modname.startswith("numba."):
            return rebuild(modname, consts, env_name)
        if modname in sys.modules:
            return rebuild(modname, consts, env_name)
        env = environment.Environment({"__name__": modname})
        env.consts[:] = consts
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
        return env

    rebuild_env._mjplan = True  # type: ignore[attr-defined]
    # the pickles name the function by module and attribute, so the unpickler finds this one
    environment._rebuild_env = rebuild_env
