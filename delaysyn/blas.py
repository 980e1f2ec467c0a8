"""Run the BLAS on one thread for small dense problems (the checks of verify/, delaysyn.ipm).

The checks do many small dense eigenvalue problems (the collocation matrices are
``(N + 1) n`` square, typically 60-250).  For these sizes a threaded OpenBLAS is
slower than one thread, by an order of magnitude when the cores are busy (the
figure and the command that measures it: docs/benchmarks.md, "BLAS threads").
The limit is set with threadpoolctl (the library scikit-learn uses for this),
for the duration of a call only.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """Inside the block the BLAS libraries loaded by this process use one thread."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def single_thread(func: F) -> F:
    """Decorator: run ``func`` inside :func:`single_thread_blas`."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with single_thread_blas():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
