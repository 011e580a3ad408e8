"""Group commit: one writer thread, one transaction (and one sync to disk) for every write that
arrived while the previous transaction was syncing.

A write is a function ``fn(con)`` run inside the writer's transaction, each in its own savepoint.
:meth:`GroupCommit.run` returns only after the transaction holding the write is committed
(``synchronous=FULL``: on disk), so an answer sent after it survives a crash of the process.
When a write raises, or the commit fails, the writes of that batch that were not committed get
the error and :attr:`epoch` grows: callers keeping state that assumed those writes went through
compare the epoch and drop that state (see
:class:`~shape_grading.study.server.service.StudyService`).
"""
from __future__ import annotations

import asyncio
import queue
import sqlite3
import threading
from typing import Any, Callable

from ..store import JudgmentStore

MAX_BATCH = 1024


class WriteFailed(Exception):
    """A write was not committed because an earlier write of its batch, or the commit, failed."""


class GroupCommit:
    """The writer thread of one judgment store: ``run`` queues a write and returns once the
    transaction holding it is committed (module docstring)."""
    def __init__(self, store: JudgmentStore, max_batch: int = MAX_BATCH):
        self.store, self.max_batch = store, max_batch
        self.epoch = 0
        self.batches = self.writes = 0  # counters (commits made, writes committed)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._start_lock = threading.Lock()

    def _ensure_thread(self) -> None:
        if self._thread is None:
            with self._start_lock:
                if self._thread is None:
                    self._thread = threading.Thread(target=self._work, name="group-commit",
                                                    daemon=True)
                    self._thread.start()

    async def run(self, fn: Callable[[sqlite3.Connection], Any], epoch: int | None = None) -> Any:
        """Run ``fn(con)`` in the next group transaction; return its result once committed.

        ``epoch``: the :attr:`epoch` the caller's state was built at; a write built on state
        older than the current epoch is refused (WriteFailed) instead of committed.
        """
        self._ensure_thread()
        loop = asyncio.get_running_loop()
        future = loop.create_future()
        self._queue.put((fn, epoch, loop, future))
        return await future

    def close(self) -> None:
        """Stop the writer thread once the writes queued before are done (waits up to 30 s)."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(30)
            self._thread = None

    # ---- writer thread --------------------------------------------------------------------
    def _work(self) -> None:
        con = self.store.connection()  # the writer thread's own connection
        while True:
            item = self._queue.get()
            if item is None:
                self.store.close()
                return
            batch = [item]
            while len(batch) < self.max_batch:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    self._queue.put(None)  # stop after this batch
                    break
                batch.append(item)
            self._commit(con, batch)

    def _commit(self, con: sqlite3.Connection, batch: list) -> None:
        results: list[tuple[bool, Any]] = []
        failed = False
        try:
            con.execute("BEGIN IMMEDIATE")
            for fn, epoch, _, _ in batch:
                if failed or (epoch is not None and epoch != self.epoch):
                    results.append((False, WriteFailed("the server's state changed while this "
                                                       "write waited; try again")))
                    continue
                con.execute("SAVEPOINT write")
                try:
                    results.append((True, fn(con)))
                    con.execute("RELEASE write")
                except Exception as exc:  # noqa: BLE001 - handed to the waiting request
                    con.execute("ROLLBACK TO write")
                    con.execute("RELEASE write")
                    results.append((False, exc))
                    failed = True
            con.execute("COMMIT")
            self.batches += 1
            self.writes += sum(ok for ok, _ in results)
        except Exception as exc:  # noqa: BLE001 - the transaction as a whole: nothing stored
            if con.in_transaction:
                con.execute("ROLLBACK")
            results = [(False, WriteFailed(f"the judgment database refused the write ({exc})"))
                       for _ in batch]
            failed = True
        if failed:
            self.epoch += 1
        for (_, _, loop, future), result in zip(batch, results):
            try:
                loop.call_soon_threadsafe(_settle, future, result)
            except RuntimeError:  # that request's event loop is gone (its client went away)
                pass


def _settle(future: asyncio.Future, result: tuple[bool, Any]) -> None:
    if future.cancelled():
        return
    ok, value = result
    if ok:
        future.set_result(value)
    else:
        future.set_exception(value)
