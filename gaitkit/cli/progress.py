"""Progress of the recipe commands on stderr.

On a terminal a click progress bar whose label names the item being
computed; elsewhere (a log file, a pipe, CI) one complete line per item,
so nothing is left half-written for the next output to glue onto; with
``-q`` nothing.  Items may weigh differently (an evaluate row with the
full-covariance MLPG costs several plain rows), so that the bar's share
and its ETA follow the work, not the count of items.
"""
from __future__ import annotations

import sys
import time

import click

__all__ = ["Progress", "quiet_requested"]


def quiet_requested() -> bool:
    """Whether the running command was given ``-q``."""
    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return False
    root = ctx.find_root()
    return bool(root.obj and root.obj.get("quiet"))


class Progress:
    """One command's progress over items of known weights.

    Parameters
    ----------
    label : str
        What is being done (``"evaluating"``); the bar's label, and the
        start of each line.
    total : float
        The sum of the items' weights.
    stream : file, optional
        Default ``sys.stderr`` (at the time of the call, so click's test
        runner sees it).
    quiet : bool, optional
        Default: the command's ``-q``.
    terminal : bool, optional
        Draw a bar (default: when `stream` is a terminal).

    Notes
    -----
    :meth:`start` names the item now being computed and counts the one
    before it as done; :meth:`done` counts an item that has just finished
    (for callers that report afterwards); :meth:`close` finishes.
    Weights are kept in hundredths on the bar.
    """

    _SCALE = 100

    def __init__(self, label, total, *, stream=None, quiet=None, terminal=None):
        self.label = label
        self.total = float(total)
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet_requested() if quiet is None else quiet
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty and isatty()) if terminal is None else terminal
        self.position = 0.0
        self.current = None             # (item, weight) being computed
        self.started = time.perf_counter()
        self.bar = None
        if not self.quiet and self.terminal:
            self.bar = click.progressbar(length=max(1, round(self.total * self._SCALE)),
                                         label=label, file=self.stream)
            self.bar.__enter__()

    # -- reporting
    def start(self, item, weight=1.0):
        """`item` (of `weight`) is being computed now; the previous one is done."""
        self._finish_current()
        self.current = (str(item), float(weight))
        if self.bar is not None:
            self.bar.label = f"{self.label}: {item}"
            self.bar.render_progress()
        elif not self.quiet:
            self._line(f"{item}")

    def done(self, item, weight=1.0, *, total=None):
        """`item` (of `weight`) has just finished; `total` updates the sum of weights."""
        self._finish_current()
        if total is not None:
            self.total = float(total)
            if self.bar is not None:
                self.bar.length = max(1, round(self.total * self._SCALE))
        self._advance(weight)
        if self.bar is not None:
            self.bar.label = f"{self.label}: {item} done"
            self.bar.render_progress()
        elif not self.quiet:
            self._line(f"{item} done")

    def close(self):
        """Count the last item as done and end the bar (a newline on a terminal)."""
        self._finish_current()
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None

    # -- internals
    def _finish_current(self):
        if self.current is not None:
            self._advance(self.current[1])
            self.current = None

    def _advance(self, weight):
        before = round(self.position * self._SCALE)
        self.position = min(self.total, self.position + weight)
        if self.bar is not None:
            self.bar.update(round(self.position * self._SCALE) - before)

    def _line(self, what):
        share = 100.0 * self.position / self.total if self.total > 0 else 100.0
        elapsed = time.perf_counter() - self.started
        click.echo(f"{self.label}: {what} ({share:.0f}%, {elapsed:.1f} s)", file=self.stream)
