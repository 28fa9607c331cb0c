"""The plain-text transport of ``gaitkit serve --stdin``: lines in, lines out.

Each input line is a command of the same table as OSC
(:data:`gaitkit.realtime.protocol.COMMANDS`), checked by the same
:class:`~gaitkit.realtime.protocol.StreamHub` with the same limits and
error texts: a line of numbers is a frame (the observed dimensions, in
the order printed on stderr at the start); ``joints name value ...``,
``reset``, ``flush``, ``config KEY VALUE [KEY VALUE ...]`` and ``status``
(answered on stdout as one line ``# status {json}``).  Blank lines and
lines starting with ``#`` are skipped.  Each output frame is one line
``index label state v1 ... vK``; stdout is flushed after every input line.
A refused line is reported on stderr with its number and skipped.
"""
from __future__ import annotations

import copy
import json
import sys

from gaitkit.realtime.factory import ReconstructorFactory
from gaitkit.realtime.protocol import COMMANDS, ServerConfig, StreamHub
from gaitkit.realtime.reconstructor import Reconstructor

__all__ = ["serve_stdin", "TextReplies", "STDIN_ADDRESS"]

#: The one "sender" of stdin mode.
STDIN_ADDRESS = ("stdin", 0)


class TextReplies:
    """Replies as text lines: ``("stdout", line)`` or ``("stderr", text)``."""

    def __init__(self, precision: int = 9):
        self.precision = precision

    def out(self, stream_id, index, label, state, values):
        text = " ".join(f"{v:.{self.precision}g}" for v in values)
        return ("stdout", f"{index} {label} {state} {text}")

    def status(self, status: dict):
        return ("stdout", "# status " + json.dumps(status, default=str))

    def error(self, code: str, text: str):
        return ("stderr", text)


def _factory(source):
    """A factory of reconstructors from a factory, a Reconstructor or a look-alike."""
    if not hasattr(source, "push"):
        return source
    if isinstance(source, Reconstructor):
        return ReconstructorFactory(source)
    return lambda: copy.deepcopy(source)


def _command(fields, dim):
    """(command, args, tags) of one line's fields, or a ``("refuse", text)``."""
    head = fields[0].lower()
    if head[0].isalpha() and head not in ("nan", "inf", "infinity", "-inf"):
        if head not in COMMANDS:
            return "refuse", (f"unknown command {' '.join(fields)[:60]!r} (expected "
                              f"{dim} numbers or one of {', '.join(COMMANDS)})",), ""
        args, tags = list(fields[1:]), ["s"] * (len(fields) - 1)
        if head in ("frame", "joints"):
            start = 1 if head == "joints" else 0
            step = 2 if head == "joints" else 1
            for k in range(start, len(args), step):
                try:
                    args[k], tags[k] = float(args[k]), "d"
                except ValueError:
                    return "refuse", (f"not a number: {args[k][:40]!r}",), ""
        return head, args, "".join(tags)
    if len(fields) != dim:
        return "refuse", (f"a frame takes {dim} values, got {len(fields)}",), ""
    try:
        values = [float(f) for f in fields]
    except ValueError as exc:
        return "refuse", (f"not a number: {exc}",), ""
    return "frame", values, "d" * dim


def serve_stdin(source, stdin=None, stdout=None, stderr=None, *, precision: int = 9,
                config: ServerConfig | None = None) -> dict:
    """The plain-text server (see the module's docstring).

    Parameters
    ----------
    source : callable or Reconstructor
        A reconstructor factory (as for :class:`StreamHub`), or one
        reconstructor (copied for each new set of settings).
    stdin, stdout, stderr : text files, optional
        ``sys.stdin`` etc. by default.
    precision : int
        Significant digits of the output values.
    config : ServerConfig, optional
        The limits (by default the server's, without the rate limits: one
        sender, who waits for each line's answer).

    Returns
    -------
    dict
        ``lines``, ``frames``, ``outputs``, ``errors`` counts.
    """
    stdin = sys.stdin if stdin is None else stdin
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    config = config or ServerConfig(rate_limit=0, error_rate=0, cpu_share=0, config_rate=1000.0)
    hub = StreamHub(_factory(source), config, replies=TextReplies(precision))
    dim = hub.input_dim
    stderr.write(f"gaitkit serve --stdin: one frame per line, {dim} values in this order: "
                 + " ".join(hub.input_names) + f"\ngaitkit serve --stdin: out: index label "
                 f"state and {hub.output_dim} values: " + " ".join(hub.output_names) + "\n")
    stderr.flush()
    counts = {"lines": 0, "frames": 0, "outputs": 0, "errors": 0}
    for number, line in enumerate(stdin, start=1):
        counts["lines"] += 1
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        errors_before = sum(hub.errors.values())
        command, args, tags = _command(fields, dim)
        replies: list = []
        if command == "refuse":
            hub.errors["bad_args"] += 1
            replies.append((("stderr", args[0]), None))
        else:
            hub.submit(command, args, tags, STDIN_ADDRESS, replies)
            while hub.has_work():
                replies += hub.run_one()
        for (kind, text), _ in replies:
            if kind == "stdout":
                stdout.write(text + "\n")
                if not text.startswith("#"):
                    counts["outputs"] += 1
            else:
                stderr.write(f"gaitkit: stdin line {number}: {text}\n")
        counts["errors"] += int(sum(hub.errors.values()) > errors_before)
        stderr.flush()
        stdout.flush()
    counts["frames"] = hub.counters["frames"]
    return counts
