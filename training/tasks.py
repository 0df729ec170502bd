"""Independent tasks (episodes) in this process, in local processes or on Ray.

Every task is a pure function call (a module-level function and its arguments, with its own
seed), so where it runs does not change its result. Results are handed to ``save`` in this
process as they arrive (the caller writes them atomically, so a killed run keeps every
finished task); a task that fails is run once more, then reported as a :class:`Failure`
naming its seed, never dropped.
"""

from __future__ import annotations

import logging
import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from . import faults

log = logging.getLogger(__name__)

__all__ = ["Failure", "Task", "run_tasks", "RETRIES"]

RETRIES = 1
"""How many times a failed task is run again."""


@dataclass(frozen=True)
class Task:
    """``fn(*args)``, known by ``key`` (unique in a run) and the episode ``seed``."""

    key: str
    seed: int
    fn: Callable[..., Any]
    args: tuple = field(default=())


@dataclass(frozen=True)
class Failure:
    """A task that failed ``1 + RETRIES`` times; ``error`` is the last error's text."""

    key: str
    seed: int
    error: str


def _call(task: Task) -> Any:
    faults.inject(task.key)
    return task.fn(*task.args)


def run_tasks(tasks: Sequence[Task], save: Callable[[Task, Any], None],
              ray_address: str | None = None, workers: int = 1,
              desc: str = "episodes") -> list[Failure]:
    """Run every task and ``save(task, result)`` each as it finishes: on Ray (joining
    ``ray_address``, or a local instance for ``ray_address="local"``), else in ``workers``
    local processes (1: in this process, in order). Returns the failures."""
    bar = _progress(len(tasks), desc)
    done = _Done(save, bar)
    try:
        if not tasks:
            return []
        if ray_address is not None:
            from .ray_support import connect

            with connect(ray_address) as ray:
                _on_ray(ray, tasks, done)
        elif workers <= 1 or len(tasks) == 1:
            _in_process(tasks, done)
        else:
            _in_processes(tasks, workers, done)
    finally:
        if bar is not None:
            bar.close()
    return done.failures


class _Done:
    """Saves results, counts progress and collects failures."""

    def __init__(self, save: Callable[[Task, Any], None], bar: Any):
        self.save, self.bar = save, bar
        self.failures: list[Failure] = []

    def ok(self, task: Task, result: Any) -> None:
        self.save(task, result)
        self._tick()

    def failed(self, task: Task, error: BaseException | str) -> None:
        text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
        text = text.strip().splitlines()[-1] if text.strip() else repr(error)
        log.error("task %s (seed %d) failed after %d retry: %s", task.key, task.seed,
                  RETRIES, text)
        self.failures.append(Failure(task.key, task.seed, text))
        self._tick()

    def _tick(self) -> None:
        if self.bar is not None:
            self.bar.update(1)


def _progress(total: int, desc: str) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm comes with the [rl] extra; no bar without it
        return None
    return tqdm(total=total, desc=desc, unit="ep", disable=None)  # None: off when not a tty


def _in_process(tasks: Sequence[Task], done: _Done) -> None:
    for task in tasks:
        for attempt in range(RETRIES + 1):
            try:
                result = _call(task)
            except Exception as err:  # recorded, not fatal to the batch
                log.warning("task %s (seed %d), attempt %d: %r", task.key, task.seed,
                            attempt + 1, err)
                if attempt == RETRIES:
                    done.failed(task, err)
            else:
                done.ok(task, result)
                break


def _in_processes(tasks: Sequence[Task], workers: int, done: _Done) -> None:
    # spawn, not fork: a forked child of a process that has run torch (cloning, before
    # DAgger's rounds) hangs in the OpenMP thread pool it inherits
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        running: dict[Future, tuple[Task, int]] = {pool.submit(_call, t): (t, 0) for t in tasks}
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                task, attempt = running.pop(fut)
                err = fut.exception()
                if err is None:
                    done.ok(task, fut.result())
                elif attempt < RETRIES:
                    log.warning("task %s (seed %d), attempt %d: %r", task.key, task.seed,
                                attempt + 1, err)
                    running[pool.submit(_call, task)] = (task, attempt + 1)
                else:
                    done.failed(task, err)


def _on_ray(ray: Any, tasks: Sequence[Task], done: _Done) -> None:
    remote = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=True)(_call)
    pending = {remote.remote(t): t for t in tasks}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            task = pending.pop(ref)
            try:
                result = ray.get(ref)
            except Exception as err:  # RayTaskError, WorkerCrashedError, ...
                done.failed(task, getattr(err, "cause", None) or err)
            else:
                done.ok(task, result)
