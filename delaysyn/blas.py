"""Run the BLAS on one thread for small dense problems (the checks of verify/, delaysyn.ipm).

The checks do many small dense eigenvalue problems (the collocation matrices are
``(N + 1) n`` square, typically 60-250).  For these sizes a threaded OpenBLAS is
slower than one thread, by an order of magnitude when the cores are busy (the
figure and the command that measures it: docs/benchmarks.md, "BLAS threads").
The limit is set with threadpoolctl (the library scikit-learn uses for this),
for the duration of a call only.  Its view of the loaded libraries (a scan of the
process's shared objects, 0.8 ms) is made once and made again only after a module
was imported (which is how a further BLAS library would be loaded; one loaded by
``ctypes`` alone is not seen until the next import); entering a limit with it costs
0.02 ms.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_controller_cache: list[Any] = []  # [(len(sys.modules) when made, the ThreadpoolController)]


def _controller() -> Any:
    """threadpoolctl's controller of the loaded libraries, made again when modules were imported since."""
    from threadpoolctl import ThreadpoolController

    if not _controller_cache or _controller_cache[0][0] != len(sys.modules):
        _controller_cache[:] = [(len(sys.modules), ThreadpoolController())]
    return _controller_cache[0][1]


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """Inside the block the BLAS libraries loaded by this process use one thread."""
    with _controller().limit(limits=1, user_api="blas"):
        yield


@contextlib.contextmanager
def numpy_single_thread() -> Iterator[None]:
    """Inside the block numpy's BLAS uses one thread where scipy's LAPACK is a library of its own.

    The wheels of numpy and scipy each ship an OpenBLAS.  A threaded library's workers spin for
    a while after each call, so a factorisation by scipy's LAPACK right after numpy's products
    competes with numpy's spinning workers for the cores (measured in :mod:`delaysyn.ipm`: the
    Schur complement's Cholesky slowed by 30-60%).  With numpy on one thread (the main one),
    scipy's workers have the other cores to themselves.  Where both use one library, nothing
    is changed.
    """
    import numpy as np

    ctl = _controller().select(user_api="blas")
    here = Path(np.__file__).resolve().parent  # numpy's wheel: numpy/.dylibs or numpy.libs beside it
    roots = (f"{here}{os.sep}", f"{here}.libs{os.sep}")
    mine = [lib.filepath for lib in ctl.lib_controllers if lib.filepath.startswith(roots)]
    others = [lib.filepath for lib in ctl.lib_controllers if not lib.filepath.startswith(roots)]
    if not mine or not others:
        yield
        return
    with ctl.select(filepath=mine).limit(limits=1):
        yield


def single_thread(func: F) -> F:
    """Decorator: run ``func`` inside :func:`single_thread_blas`."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with single_thread_blas():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
