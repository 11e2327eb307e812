"""Progress of long work, on a terminal and off it.

On a terminal (stderr is a TTY) a rich bar that disappears when the work ends. Anywhere else (a CI
log, ``nohup``, a notebook, a pipe) rich draws nothing, so long commands looked hung for minutes:
there :class:`Progress` prints plain lines instead, ``skysep evaluate: 12/40 (30 %), 45 s`` -- one
when the stage changes and at most one every ``every_s`` seconds otherwise, plus a last one with
the total time; nothing in the first :data:`PLAIN_QUIET_S` seconds (a job that fails on its input
says so in one line, and a short job prints no progress at all); a stage that runs long without
news still gets a line every :data:`PLAIN_HEARTBEAT_S` seconds, from a small watcher thread.
Lines go to stderr, so a command's own output on stdout stays clean to pipe.
"""

from __future__ import annotations

import sys
import threading
import time

PLAIN_EVERY_S = 10.0
"""Seconds between two plain progress lines of the same stage."""
PLAIN_HEARTBEAT_S = 30.0
"""A plain line at least this often while a stage runs without telling (complexity's windows)."""
PLAIN_QUIET_S = 2.0
"""No plain line in a job's first seconds: input errors come then, as one line of their own, and a
job this short needs no progress."""


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class Progress:
    """``with Progress("evaluate", total=None) as p: p.update(completed=k, total=n, description=...)``.

    ``plain`` forces the plain lines (True) or the bar (False); by default the bar on a TTY.
    ``note`` is extra text after the counts (the training's last figures); ``every_s``: seconds
    between plain lines of one stage (default :data:`PLAIN_EVERY_S`).
    """

    def __init__(
        self,
        label: str,
        total: int | None = None,
        plain: bool | None = None,
        every_s: float | None = None,
        stream=None,
    ):
        self.label, self.total = label, total
        self.every_s = PLAIN_EVERY_S if every_s is None else every_s  # read now: settable module-wide
        self.quiet_s, self.heartbeat_s = PLAIN_QUIET_S, PLAIN_HEARTBEAT_S
        self._printed = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._watch = None
        self.stream = stream if stream is not None else sys.stderr
        self.plain = (not _isatty(self.stream)) if plain is None else plain
        self.description, self.completed, self.note = label, 0, ""
        self._bar = self._task = None
        self._t0 = self._last = 0.0

    def __enter__(self) -> Progress:
        self._t0 = time.perf_counter()
        self._last = -float("inf")
        if not self.plain:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.fields[note]}"),
                console=Console(file=self.stream),
                transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, note="")
        else:
            self._watch = threading.Thread(target=self._watcher, name="skysep-progress", daemon=True)
            self._watch.start()
        return self

    def _watcher(self) -> None:
        """Plain mode: the first line once the quiet seconds are over, then a heartbeat."""
        while not self._stop.wait(min(0.25, self.quiet_s / 4 + 0.01)):
            now = time.perf_counter()
            with self._lock:
                due = not self._printed or now - self._last >= self.heartbeat_s
                if now - self._t0 >= self.quiet_s and due:
                    self._line(now)

    def update(
        self,
        completed: int | None = None,
        total: int | None = None,
        description: str | None = None,
        advance: int = 0,
        note: str | None = None,
    ) -> None:
        """Set any of the counts, the stage's description or the note; prints a plain line when due."""
        changed = description is not None and description != self.description
        if total is not None:
            self.total = total
        if completed is not None:
            self.completed = completed
        self.completed += advance
        if description is not None:
            self.description = description
        if note is not None:
            self.note = note
        if self._bar is not None:
            self._bar.update(
                self._task, completed=self.completed, total=self.total, description=self.description, note=self.note
            )
            return
        now = time.perf_counter()
        if now - self._t0 < self.quiet_s:
            return
        with self._lock:
            if changed or not self._printed or now - self._last >= self.every_s:
                self._line(now)

    def _line(self, now: float) -> None:
        self._last, self._printed = now, True
        count = ""
        if self.total:
            count = f": {self.completed:,}/{self.total:,} ({100 * self.completed / self.total:.0f} %)"
        elif self.completed:
            count = f": {self.completed:,}"
        note = f", {self.note}" if self.note else ""
        print(f"{self.description}{count}{note}, {_hms(now - self._t0)} elapsed", file=self.stream, flush=True)

    def __exit__(self, exc_type, exc, tb) -> None:
        self._stop.set()
        if self._watch is not None:
            self._watch.join()
        if self._bar is not None:
            self._bar.stop()
        elif exc_type is None and self._printed:
            print(f"{self.label}: done in {_hms(time.perf_counter() - self._t0)}", file=self.stream, flush=True)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
