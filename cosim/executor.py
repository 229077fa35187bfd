"""The one place where tasks run: this process, a local process pool, or a Dask cluster.

:class:`Executor` runs ``fn(task, emit)`` for every task; each item a task passes to ``emit``
reaches ``on_result(task_number, item)`` in the calling process as soon as it is produced, or
within :data:`BATCH_S` when items come faster than that (local pool: through a queue; Dask:
through a ``distributed.Queue`` on the scheduler; both in batches; in-process: at once), so the
caller can store each point as it is done and show progress point by point.

- ``workers=0``: in this process (tests, debugging);
- ``workers=N`` (default 2): N local worker processes started with the 'spawn' method (no fork
  after an FMU is loaded), kept for the executor's life (each keeps its runner: one FMU
  instance). A worker whose parent process dies ends itself within a second (the kernel's
  parent-death signal, and a watchdog thread), so a SIGKILLed sweep leaves no worker running;
- ``scheduler``: a Dask scheduler address (``tcp://host:8786``) or ``distributed.Client``; the
  workers need this project installed and the FMU at the same path.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any


def _is_fmu_resources(path: str) -> bool:
    """Whether a sys.path entry is an unzipped FMU's resources folder (pythonfmu puts it there)."""
    return os.path.basename(os.path.normpath(path)) == "resources" and os.path.isfile(
        os.path.join(path, os.pardir, "modelDescription.xml")
    )


@contextlib.contextmanager
def _host_sys_path():
    """sys.path without FMU resources folders while worker processes are spawned.

    A spawned process inherits its parent's sys.path; once a pythonfmu FMU is loaded in the
    parent, that path starts with the FMU's temporary resources folder, whose bundled copy of
    gearbox_fmu the worker would import instead of the installed one (no numba cache there:
    a full JIT compile, ~80 s per worker, and a folder that vanishes when the parent closes its FMU).
    """
    saved = list(sys.path)
    sys.path[:] = [p for p in saved if not _is_fmu_resources(p)]
    try:
        yield
    finally:
        sys.path[:] = saved


# ------------------------------------------------------------------ in a local worker
_QUEUE: Any = None


def _die_with_parent(parent: int) -> None:
    """End this process when ``parent`` is gone: PR_SET_PDEATHSIG (Linux) and a watchdog thread."""
    import signal
    import time

    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _init_worker(q: Any, parent: int) -> None:
    import faulthandler

    global _QUEUE
    _die_with_parent(parent)  # (this module's import ran cosim/__init__: scipy first, see there)
    faulthandler.enable()  # a worker that dies says where
    _QUEUE = q


#: a worker hands its items on in batches at most about this old [s]
BATCH_S = 0.25


class _Batches:
    """A task's items, handed to ``send(list)`` in batches, in order: an item made at least
    :data:`BATCH_S` after the previous one goes at once (with any waiting), others wait for more,
    and a watcher thread sends what has waited BATCH_S. Fast items (a map's points: tens of ms)
    then cost the caller one wake-up and one message per batch instead of one each, and none waits
    for a slow one; a kill loses at most BATCH_S of work. :meth:`close` sends the rest."""

    def __init__(self, send: Callable[[list], None]) -> None:
        self.send, self.items = send, []
        self.first = self.last = time.monotonic()
        self.lock = threading.Lock()  # (held while sending: batches leave in order)
        self.closed = threading.Event()
        self.watcher = threading.Thread(target=self._watch, daemon=True, name="item-batches")
        self.watcher.start()

    def add(self, item: Any) -> None:
        with self.lock:
            now = time.monotonic()
            if not self.items:
                self.first = now
            self.items.append(item)
            if now - self.last >= BATCH_S:  # a slow item: nothing to gain by waiting
                self._send()
            self.last = now

    def _watch(self) -> None:
        while not self.closed.wait(BATCH_S / 4):
            with self.lock:
                if self.items and time.monotonic() - self.first >= BATCH_S:
                    self._send()

    def _send(self) -> None:
        items, self.items = self.items, []
        self.send(items)

    def close(self) -> None:
        self.closed.set()
        self.watcher.join()
        with self.lock:
            if self.items:
                self._send()


def _call(fn: Callable, number: int, task: Any) -> None:
    """Run one task in a local worker; its items (in batches), then ('done'/'error', ...), go to
    the queue."""
    out = _Batches(lambda items: _QUEUE.put(("items", number, items)))
    try:
        fn(task, out.add)
    except BaseException as exc:
        out.close()  # what the task made before it failed stays delivered
        _QUEUE.put(("error", number, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        return
    out.close()
    _QUEUE.put(("done", number, None))


def _dask_call(task: Any, number: int, fn: Callable, queue_name: str) -> int:
    """A task on a Dask worker: its items go to the scheduler's queue in batches (:class:`_Batches`)."""
    from distributed import Queue

    q = Queue(queue_name)
    n = 0

    def send(items: list) -> None:
        nonlocal n
        q.put((number, items))
        n += len(items)

    out = _Batches(send)
    try:
        fn(task, out.add)
    finally:
        out.close()
    return n


def _fmu_paths_dropper() -> Callable[[], bool]:
    """A function for every Dask worker, before its first task: drop FMU resources from sys.path.

    Nested, so that it is pickled by value: running it imports nothing of this project.
    """

    def drop() -> bool:
        import os
        import sys

        def fmu(p: str) -> bool:
            return os.path.basename(os.path.normpath(p)) == "resources" and os.path.isfile(
                os.path.join(p, os.pardir, "modelDescription.xml")
            )

        sys.path[:] = [p for p in sys.path if not fmu(p)]
        return "gearbox_fmu" in sys.modules

    return drop



class WorkerError(RuntimeError):
    """A task raised in a worker, or a worker process died."""


class Executor:
    """Runs tasks in this process, on local worker processes or on Dask (see the module docstring)."""

    def __init__(self, workers: int = 2, scheduler: Any = None) -> None:
        self.scheduler = scheduler
        self.workers = int(workers)
        self._pool = self._queue = self._client = None
        self._own_client = False
        if scheduler is not None:
            from distributed import Client

            self._own_client = not isinstance(scheduler, Client)
            self._client = Client(scheduler) if self._own_client else scheduler
            # workers spawned by a process that had loaded an FMU inherit its resources folder
            self._client.run(_fmu_paths_dropper())
            self.workers = len(self._client.scheduler_info()["workers"])
            self.where = str(getattr(self._client.scheduler, "address", scheduler))
        elif self.workers > 0:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            ctx = mp.get_context("spawn")
            self._queue = ctx.Queue()
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx, initializer=_init_worker,
                initargs=(self._queue, os.getpid()),
            )
            self.where = "local"
        else:
            self.where = "in-process"

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._queue.close()
            self._pool = self._queue = None
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None

    def run(
        self, fn: Callable, tasks: Sequence, on_result: Callable[[int, Any], None], key: str = "task"
    ) -> None:
        """``fn(task, emit)`` for every task; ``on_result(task_number, item)`` for every emitted item.

        A task that raises stops the run with :class:`WorkerError` (its message and traceback);
        the items already delivered stay delivered.
        """
        if not tasks:
            return
        if self._client is not None:
            return self._run_dask(fn, tasks, on_result, key)
        if self._pool is None:
            for k, t in enumerate(tasks):
                fn(t, lambda item, k=k: on_result(k, item))
            return
        with _host_sys_path():  # the workers are spawned by the submissions
            futs = [self._pool.submit(_call, fn, k, t) for k, t in enumerate(tasks)]
        left = set(range(len(tasks)))
        try:
            while left:
                try:
                    kind, k, item = self._queue.get(timeout=0.5)
                except queue.Empty:
                    for f in futs:
                        if f.done() and f.exception() is not None:
                            raise WorkerError(
                                f"a worker process died ({type(f.exception()).__name__}: {f.exception()}; "
                                "a crash in the FMU?)"
                            ) from f.exception()
                    continue
                if kind == "items":
                    for it in item:
                        on_result(k, it)
                elif kind == "done":
                    left.discard(k)
                else:
                    raise WorkerError(f"task {k} failed in a worker: {item}")
        finally:
            for f in futs:
                f.cancel()

    def _run_dask(self, fn: Callable, tasks: Sequence, on_result: Callable, key: str) -> None:
        import uuid

        from distributed import Queue

        qname = f"{key}-items-{uuid.uuid4().hex[:12]}"
        q = Queue(qname, client=self._client)
        futs = self._client.map(
            _dask_call, list(tasks), range(len(tasks)), fn=fn, queue_name=qname, pure=False,
            key=[f"{key}-{k}" for k in range(len(tasks))],
        )

        def drain(wait: float | None) -> int:
            try:
                got = q.get(timeout=wait, batch=True) if wait is None else [q.get(timeout=wait)]
            except TimeoutError:
                return 0
            got += q.get(batch=True) if wait is not None else []
            for k, items in got:
                for item in items:
                    on_result(k, item)
            return len(got)

        try:
            left = list(range(len(futs)))
            while left:
                drain(0.5)
                still = []
                for k in left:
                    f = futs[k]
                    if f.status in ("pending", "lost"):  # lost: its worker died, Dask reschedules it
                        still.append(k)
                    elif f.status != "finished":  # KilledWorker, or the task raised
                        drain(None)  # what the task emitted before it failed stays delivered
                        exc = f.exception()
                        raise WorkerError(f"task {k} failed on Dask: {type(exc).__name__}: {exc}") from exc
                left = still
            drain(None)  # every task returned after its last put: the queue now holds the rest
        finally:
            for f in futs:
                f.cancel()
            with contextlib.suppress(Exception):
                q.close()
