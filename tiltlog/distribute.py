"""Independent calls of one function, on local worker processes or on a ``dask.distributed`` cluster.

What a command with many logs (``survey``, ``check``) hands out: ``fn(*args)`` for each ``args`` of
``calls``, results yielded as they finish (:func:`run_calls`). Three places to run:

- ``jobs=1`` (or one call): in this process, in order;
- ``jobs>1``: a local fork pool (:func:`tiltlog.parallel.worker_pool`: BLAS one thread per worker,
  refused with a reason where fork is unsafe, then in this process);
- ``scheduler=ADDRESS``: a ``dask.distributed`` scheduler's workers (``pip install 'tiltlog[dask]'``);
  ``fn`` and its arguments must pickle, and tiltlog must be installed on the workers.

At most ``2 x workers`` calls are in flight at a time, so the inputs handed out and the results
waiting stay bounded however many calls there are. A worker that dies (killed, out of memory) does
not end the run: the calls it held come back with ``died`` set, and a new pool takes the rest. An
exception raised by ``fn`` itself is raised here, as from a plain call.
"""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from tiltlog.errors import TiltlogError

__all__ = ["Done", "DaskUnavailable", "run_calls"]


class DaskUnavailable(TiltlogError):
    """``--scheduler`` without ``dask.distributed`` installed, or a scheduler that cannot be reached."""


@dataclass(frozen=True)
class Done:
    """One finished call: its index in ``calls``, its value, or why its worker died (then ``value`` is None)."""

    index: int
    value: Any = None
    died: str | None = None


def _serial(fn, calls) -> Iterator[Done]:
    for i, args in enumerate(calls):
        yield Done(i, fn(*args))


def _local(fn, calls, jobs: int, say) -> Iterator[Done]:
    from tiltlog.parallel import worker_pool

    queue = list(enumerate(calls))[::-1]
    while queue:
        pool, why = worker_pool(jobs)
        if pool is None:
            if why:
                say(f"one call at a time in this process ({why})")
            for i, args in queue[::-1]:
                yield Done(i, fn(*args))
            return
        running: dict[cf.Future, int] = {}
        broken = None
        with pool:
            while (queue or running) and broken is None:
                while queue and len(running) < 2 * jobs:
                    i, args = queue.pop()
                    running[pool.submit(fn, *args)] = i
                finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    i = running.pop(fut)
                    try:
                        value = fut.result()
                    except cf.process.BrokenProcessPool as exc:
                        broken = f"its worker process died ({exc or 'killed'})"
                        yield Done(i, died=broken)
                    else:
                        yield Done(i, value)
            for i in running.values():  # the calls the dead pool still held; a new pool takes the queue
                yield Done(i, died=broken)
            running.clear()


_LIMITED = False


def _on_dask_worker(fn, *args):
    """``fn(*args)`` on a Dask worker, whose BLAS is first limited to one thread (once per process: the
    worker's threads are the parallelism, as :func:`tiltlog.parallel.worker_pool`'s initializer does locally)."""
    global _LIMITED
    if not _LIMITED:
        from tiltlog.parallel import limit_command_blas

        limit_command_blas()
        _LIMITED = True
    return fn(*args)


def _dask(fn, calls, scheduler: str, say) -> Iterator[Done]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise DaskUnavailable("--scheduler needs dask.distributed: pip install 'tiltlog[dask]'") from None
    try:
        client = Client(scheduler, timeout=20, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DaskUnavailable(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from None
    try:
        workers = client.scheduler_info().get("workers", {})
        threads = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
        say(f"on the Dask cluster at {scheduler} ({len(workers)} workers, {threads} threads)")
        queue = list(enumerate(calls))[::-1]
        index: dict[str, int] = {}

        def submit():
            i, args = queue.pop()
            fut = client.submit(_on_dask_worker, fn, *args, pure=False)
            index[fut.key] = i
            return fut

        first = [submit() for _ in range(min(len(queue), 2 * threads))]
        ac = as_completed(first, loop=client.loop)  # this client's loop: it is not the default client
        for fut in ac:
            i = index.pop(fut.key)
            if fut.status == "error":
                error = fut.exception()
                if isinstance(error, Exception) and not _is_lost_worker(error):
                    raise error
                done = Done(i, died=f"its Dask worker died ({type(error).__name__})")
            else:
                done = Done(i, fut.result())
            fut.release()
            yield done
            if queue:
                ac.add(submit())
    finally:
        client.close()


def _is_lost_worker(exc: BaseException) -> bool:
    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover
        return False
    return isinstance(exc, KilledWorker)


def run_calls(fn: Callable[..., Any], calls: Sequence[tuple], *, jobs: int = 1, scheduler: str | None = None,
              say: Callable[[str], None] = lambda _m: None) -> Iterator[Done]:
    """``fn(*args)`` for each ``args`` in ``calls``, yielded as each finishes (in any order; see the module's text).

    ``say`` is told how the calls run when that is not the obvious (a cluster, a refused pool).
    """
    if not calls:
        return iter(())
    if scheduler:
        return _dask(fn, calls, scheduler, say)
    if jobs > 1 and len(calls) > 1:
        return _local(fn, calls, min(jobs, len(calls)), say)
    return _serial(fn, calls)
