"""The terminal's progress line for ``pcg plan`` and ``pcg check``: the planner's stage and its
fraction on stderr (rich), shown only when stderr is a terminal and ``--quiet`` is not given.

The line is transient: it is erased when planning ends and around every line ``check`` prints,
so stdout (a pipe or the same terminal) never gets any of it.
"""

from __future__ import annotations

import contextlib
import sys
from types import TracebackType
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

QUIET_HELP = "no progress line on stderr (it is shown only when stderr is a terminal)"


def progress_wanted(quiet: bool, stream: TextIO | None = None) -> bool:
    """Whether to show progress: not ``quiet`` and ``stream`` (stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    return not quiet and stream.isatty()


class ProgressLine(contextlib.AbstractContextManager["ProgressLine"]):
    """One progress line ("paper.json: cubes ━━━━╺━━━  45% 0:00:03"), or nothing if not
    ``enabled``. ``update`` is a pcg progress callback."""

    def __init__(self, enabled: bool, label: str = "") -> None:
        self.enabled = enabled
        self._label = label
        self._stage = "starting"
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> ProgressLine:
        if not self.enabled:
            return self
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            SpinnerColumn,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
        )

        self._progress = Progress(
            SpinnerColumn(),
            TextColumn("{task.description}", markup=False),
            BarColumn(),
            TaskProgressColumn(),
            TimeElapsedColumn(),
            console=Console(file=sys.stderr),
            transient=True,
            redirect_stdout=False,
            redirect_stderr=False,
            # No refresh thread: the planner forks cell workers (and check its design
            # workers) only from a single-threaded process (service.local_fanout), so a thread
            # here would make every plan on a terminal run serially.
            auto_refresh=False,
        )
        self._task = self._progress.add_task(self._description(), total=1.0)
        self._progress.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def update(self, stage: str, fraction: float) -> None:
        """Show ``stage`` at ``fraction`` (in [0, 1]) of it."""
        if self._progress is None or self._task is None:
            return
        self._stage = stage
        completed = min(1.0, max(0.0, float(fraction)))
        for task in self._progress.tasks:
            if task.id == self._task:
                # A stage that reached 100% finished the task for rich (a frozen clock, no
                # spinner); the next stage starts over.
                task.finished_time = None
        # Drawn at once (the planner reports a few dozen times per plan), so that even a
        # short stage shows; the clock and spinner move with each report.
        self._progress.update(
            self._task, completed=completed, description=self._description(), refresh=True
        )

    def relabel(self, label: str) -> None:
        """Name what is being planned now (a design of ``check``); the stage starts over."""
        self._label = label
        self.update("starting", 0.0)

    def write(self, line: str, stream: TextIO | None = None) -> None:
        """Write ``line`` to ``stream`` (stdout) with the progress line out of its way."""
        stream = sys.stdout if stream is None else stream
        if self._progress is not None:
            self._progress.stop()  # erases the line (transient)
        stream.write(line)
        stream.flush()
        if self._progress is not None:
            self._progress.start()

    def _description(self) -> str:
        return f"{self._label}: {self._stage}" if self._label else self._stage
