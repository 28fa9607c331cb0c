"""BVH motion files: read any hierarchy, write files other tools import.

Reading accepts ``ROOT``/``JOINT``/``End Site`` blocks, any subset and order
of the six channels per joint (orders may differ from joint to joint, as in
CMU's BVH conversions), any ``Frame Time``, CRLF or LF line ends, tabs and
repeated blanks.  Anything else is an :class:`~gaitkit.errors.HTKFormatError`
naming the file, line and column.

Writing produces the layout of the common exporters, which Blender's
line-based importer needs: braces on their own lines, ``OFFSET`` then
``CHANNELS`` (``CHANNELS 0`` for a fixed joint) on the next two lines,
``Frames: N`` and ``Frame Time: t`` lines, one frame per line, tab
indentation; values are written with Python's shortest round-trip repr, so
``read_bvh(write_bvh(m))`` gives back exactly ``m``.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.mocap.skeleton import (POSITION_CHANNELS, ROTATION_CHANNELS, Pose, Skeleton,
                                    channels_to_pose, forward_kinematics, pose_to_channels)

__all__ = ["Motion", "read_bvh", "parse_bvh", "write_bvh", "format_bvh"]

_FIELD = re.compile(r"\S+")
_LINE_END = re.compile(r"\r\n|\r|\n")
_CHANNELS = set(POSITION_CHANNELS) | set(ROTATION_CHANNELS)


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeleton and its channel values.

    Parameters
    ----------
    skeleton : Skeleton
    frame_time : float
        Seconds per frame (``Frame Time``).
    values : ndarray, shape (T, C)
        Channel values in the file's order; degrees for rotations, BVH units
        for positions.
    name : str
        A name for messages (the file's stem when read).
    """

    skeleton: Skeleton
    frame_time: float
    values: np.ndarray
    name: str = ""

    def __post_init__(self):
        values = np.asarray(self.values, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != self.skeleton.n_channels:
            raise UsageError(f"motion values have shape {values.shape}; the skeleton "
                             f"has {self.skeleton.n_channels} channels")
        if not (self.frame_time > 0 and math.isfinite(self.frame_time)):
            raise UsageError(f"frame time must be a positive number, got {self.frame_time!r}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "frame_time", float(self.frame_time))

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def pose(self) -> Pose:
        """Local transforms of every joint (:func:`channels_to_pose`)."""
        return channels_to_pose(self.skeleton, self.values)

    def positions(self, *, end_sites: bool = False):
        """World joint positions, shape (T, J, 3) (plus End Sites, (T, E, 3))."""
        out = forward_kinematics(self.skeleton, self.pose(), end_sites=end_sites)
        return (out[0], out[2]) if end_sites else out[0]

    @classmethod
    def from_pose(cls, skeleton: Skeleton, pose: Pose, frame_time: float, name: str = ""):
        """The motion whose channels give `pose`."""
        return cls(skeleton, frame_time, pose_to_channels(skeleton, pose), name)


# ---------------------------------------------------------------------------
# reading

class _Tokens:
    """Whitespace-separated tokens of the hierarchy, with line and column."""

    def __init__(self, lines, path, first_line):
        self.path = path
        self.items = []          # (text, line, column)
        self.line_of_motion = None
        for no, raw in enumerate(lines, start=first_line):
            stripped = raw.strip()
            if stripped.upper() == "MOTION":
                self.line_of_motion = no
                break
            for m in _FIELD.finditer(raw):
                self.items.append((m.group(), no, m.start() + 1))
        self.pos = 0
        self.last_line = first_line + len(lines) - 1

    def error(self, message, tok=None):
        if tok is None:
            tok = self.items[self.pos] if self.pos < len(self.items) else None
        if tok is None:
            line = self.line_of_motion or self.last_line
            return HTKFormatError(message + " (hierarchy ends here)", self.path, line=line)
        return HTKFormatError(message, self.path, line=tok[1], column=tok[2])

    def peek(self):
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, what):
        tok = self.peek()
        if tok is None:
            raise self.error(f"expected {what}")
        self.pos += 1
        return tok

    def expect(self, word, context):
        tok = self.next(f"'{word}' {context}")
        if tok[0] != word:
            raise self.error(f"expected '{word}' {context}, found '{tok[0]}'", tok)
        return tok

    def number(self, what):
        tok = self.next(what)
        try:
            value = float(tok[0])
        except ValueError:
            raise self.error(f"expected {what}, found '{tok[0]}'", tok) from None
        if not math.isfinite(value):
            raise self.error(f"{what} must be finite, found '{tok[0]}'", tok)
        return value

    def rest_of_line(self, line):
        """All tokens left on `line` (a joint name may contain blanks)."""
        out = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line:
            out.append(self.items[self.pos])
            self.pos += 1
        return out


def _open_joint(toks, keyword_tok, parent, acc):
    """Read ``ROOT|JOINT name {``, its OFFSET and CHANNELS into `acc` (lists).

    Returns
    -------
    j, name
        The new joint's index and name; its children and ``}`` are left
        to :func:`_parse_hierarchy`.
    """
    name_toks = toks.rest_of_line(keyword_tok[1])
    brace_on_line = bool(name_toks) and name_toks[-1][0] == "{"
    if brace_on_line:
        name_toks = name_toks[:-1]
    if not name_toks:
        raise toks.error(f"{keyword_tok[0]} without a joint name", keyword_tok)
    name = " ".join(t[0] for t in name_toks)
    if name in acc["index"]:
        raise toks.error(f"joint name '{name}' used twice", name_toks[0])
    if not brace_on_line:
        toks.expect("{", f"after {keyword_tok[0]} {name}")
    j = len(acc["names"])
    acc["index"][name] = j
    acc["names"].append(name)
    acc["parents"].append(parent)
    acc["offsets"].append(None)
    acc["channels"].append(())
    acc["end_sites"].append(None)

    toks.expect("OFFSET", f"as the first entry of joint {name}")
    acc["offsets"][j] = [toks.number(f"OFFSET value of joint {name}") for _ in range(3)]
    tok = toks.peek()
    if tok is not None and tok[0] == "CHANNELS":
        toks.pos += 1
        count_tok = toks.next(f"channel count of joint {name}")
        try:
            count = int(count_tok[0])
        except ValueError:
            raise toks.error(f"expected a channel count for joint {name}, "
                             f"found '{count_tok[0]}'", count_tok) from None
        if not 0 <= count <= 6:
            raise toks.error(f"joint {name} has {count} channels; 0 to 6 are allowed", count_tok)
        chans = []
        for _ in range(count):
            ctok = toks.next(f"a channel name of joint {name}")
            if ctok[0] not in _CHANNELS:
                raise toks.error(f"unknown channel '{ctok[0]}' in joint {name} "
                                 f"(expected {'/'.join(POSITION_CHANNELS + ROTATION_CHANNELS)}; "
                                 f"CHANNELS says {count})", ctok)
            if ctok[0] in chans:
                raise toks.error(f"channel '{ctok[0]}' repeated in joint {name}", ctok)
            chans.append(ctok[0])
        acc["channels"][j] = tuple(chans)
    # A joint without CHANNELS is legal (a fixed joint).
    return j, name


def _parse_hierarchy(toks, root_tok, acc):
    """Parse ``ROOT name { ... }`` and every joint below it into `acc` (lists).

    The open joints are kept on an explicit stack, not Python's: a
    hierarchy nested thousands deep is read like any other instead of
    exhausting the recursion limit.
    """
    stack = [_open_joint(toks, root_tok, -1, acc)]
    while stack:
        j, name = stack[-1]
        tok = toks.next(f"'}}' closing joint {name}")
        word = tok[0]
        if word == "}":
            stack.pop()
        elif word == "JOINT":
            stack.append(_open_joint(toks, tok, j, acc))
        elif word == "End":
            site = toks.next("'Site' after 'End'")
            if site[0] != "Site":
                raise toks.error(f"expected 'End Site', found 'End {site[0]}'", site)
            if acc["end_sites"][j] is not None:
                raise toks.error(f"joint {name} has a second End Site", tok)
            toks.expect("{", "after End Site")
            toks.expect("OFFSET", "in End Site")
            acc["end_sites"][j] = [toks.number(f"End Site OFFSET value of joint {name}")
                                   for _ in range(3)]
            toks.expect("}", f"closing the End Site of joint {name}")
        elif word in ("OFFSET", "CHANNELS"):
            raise toks.error(f"{word} repeated or out of place in joint {name} "
                             f"(OFFSET then CHANNELS must come first)", tok)
        else:
            raise toks.error(f"expected JOINT, End Site or '}}' in joint {name}, "
                             f"found '{word}'", tok)


def _parse_header_line(line, no, key, path):
    """Value text after ``key`` (``Frames:`` / ``Frame Time:``) on line `no`."""
    text = line.strip()
    if not text.lower().startswith(key.lower()):
        raise HTKFormatError(f"expected '{key}', found '{text[:40]}'", path, line=no, column=1)
    return text[len(key):].strip()


def _motion_header(lines, i, key, after, convert, what, path):
    """The ``Frames:`` or ``Frame Time:`` line, the first non-blank one from index `i`.

    Parameters
    ----------
    lines : list of str
    i : int
        0-based index where to start looking.
    key : str
        ``"Frames:"`` or ``"Frame Time:"``.
    after : str
        What the line follows, for the error at the end of the file.
    convert : callable
        ``int`` or ``float``, applied to the value text.
    what : str
        What the value should be, for the error when `convert` fails.
    path : str

    Returns
    -------
    value, text, index
        The converted value, its text and the line's 0-based index.
    """
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise HTKFormatError(f"expected '{key}' after {after}", path, line=len(lines))
    text = _parse_header_line(lines[i], i + 1, key, path)
    try:
        value = convert(text)
    except ValueError:
        raise HTKFormatError(f"expected {what}, found '{text}'", path, line=i + 1) from None
    return value, text, i


def parse_bvh(text: str, path="<string>", name: str = "") -> Motion:
    """Parse the text of a BVH file.

    Parameters
    ----------
    text : str
        The whole file.
    path : str
        Used in error messages.
    name : str
        The motion's name.

    Returns
    -------
    Motion

    Raises
    ------
    HTKFormatError
        With the line (and column) of the first problem.
    """
    lines = _LINE_END.split(text)
    first = next((i for i, l in enumerate(lines) if l.strip()), None)
    if first is None:
        raise HTKFormatError("empty file, expected 'HIERARCHY'", path, line=1)
    if lines[first].strip().upper() != "HIERARCHY":
        raise HTKFormatError(f"expected 'HIERARCHY', found '{lines[first].strip()[:40]}'",
                             path, line=first + 1, column=1)
    toks = _Tokens(lines[first + 1:], path, first + 2)

    acc = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": [],
           "index": {}}
    while toks.peek() is not None:
        tok = toks.next("ROOT")
        if tok[0] != "ROOT":
            raise toks.error(f"expected 'ROOT' or 'MOTION', found '{tok[0]}'", tok)
        _parse_hierarchy(toks, tok, acc)
    if not acc["names"]:
        raise toks.error("no ROOT joint in the hierarchy")
    if toks.line_of_motion is None:
        raise HTKFormatError("no MOTION section", path, line=len(lines))

    skeleton = Skeleton(names=tuple(acc["names"]), parents=np.array(acc["parents"]),
                        offsets=np.array(acc["offsets"], dtype=np.float64),
                        channels=tuple(acc["channels"]), end_sites=tuple(acc["end_sites"]))

    # MOTION: Frames, Frame Time, then one line per frame.
    i = toks.line_of_motion  # 0-based index of the line after MOTION
    n_frames, _, i = _motion_header(lines, i, "Frames:", "MOTION", int,
                                    "a whole number of frames", path)
    if n_frames < 0:
        raise HTKFormatError(f"negative number of frames {n_frames}", path, line=i + 1)
    i += 1
    frame_time, ft_text, i = _motion_header(lines, i, "Frame Time:", "'Frames:'", float,
                                            "a frame time in seconds", path)
    if not (frame_time > 0 and math.isfinite(frame_time)):
        raise HTKFormatError(f"frame time must be a positive number of seconds, "
                             f"found '{ft_text}'", path, line=i + 1)
    i += 1

    n_channels = skeleton.n_channels
    body = lines[i:]
    if n_channels == 0:
        # nothing is keyed: each frame is a blank line.  The lines must be
        # there, or 'Frames: 20000000' in a 100-byte file would make 20
        # million frames for the next step to expand into joint transforms.
        if body and body[-1] == "":
            body.pop()          # after the file's last line end
        if len(body) < n_frames:
            raise HTKFormatError(f"'Frames: {n_frames}' but the file has {len(body)} frame "
                                 f"lines (a skeleton without channels has one blank line "
                                 f"per frame)", path, line=i + len(body) + 1)
        for no, l in enumerate(body, start=i + 1):
            if l.strip():
                raise HTKFormatError(f"'{l.strip()[:20]}' on a frame line, but the "
                                     f"hierarchy has no channels", path, line=no,
                                     column=_column_of(l, 0))
        return Motion(skeleton, frame_time, np.zeros((n_frames, 0)), name)
    while body and not body[-1].strip():
        body.pop()
    rows = [(no, l) for no, l in enumerate(body, start=i + 1) if l.strip()]
    if len(rows) != n_frames:
        where = rows[n_frames][0] if len(rows) > n_frames else (i + len(body) + 1 if body else i + 1)
        raise HTKFormatError(f"'Frames: {n_frames}' but the file has {len(rows)} frame lines",
                             path, line=where)
    values = np.empty((n_frames, n_channels))
    for f, (no, l) in enumerate(rows):
        parts = l.split()
        if len(parts) != n_channels:
            raise HTKFormatError(f"frame {f} has {len(parts)} values, the hierarchy has "
                                 f"{n_channels} channels", path, line=no)
        try:
            values[f] = [float(p) for p in parts]
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            col = _column_of(l, parts.index(bad))
            raise HTKFormatError(f"frame {f}: '{bad}' is not a number", path,
                                 line=no, column=col) from None
    if not np.all(np.isfinite(values)):
        f, c = np.argwhere(~np.isfinite(values))[0]
        no = rows[f][0]
        raise HTKFormatError(f"frame {f}: channel {skeleton.channel_names()[c]} is "
                             f"{values[f, c]} (not finite)", path, line=no,
                             column=_column_of(rows[f][1], c))
    return Motion(skeleton, frame_time, values, name)


def _is_float(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _column_of(line, k):
    """1-based column of the k-th whitespace-separated field of `line`."""
    for count, m in enumerate(_FIELD.finditer(line)):
        if count == k:
            return m.start() + 1
    return 1


def read_bvh(path) -> Motion:
    """Read a BVH file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Motion
        Named after the file's stem.

    Raises
    ------
    HTKFormatError
        The file is not valid BVH (file, line and column in the message).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        raw = f.read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    stem = os.path.splitext(os.path.basename(path))[0]
    return parse_bvh(text, path, stem)


# ---------------------------------------------------------------------------
# writing

def _num(x: float) -> str:
    r = repr(float(x))
    return "0" if r in ("0.0", "-0.0") else (r[:-2] if r.endswith(".0") else r)


def format_bvh(motion: Motion) -> str:
    """The BVH text of `motion` (see :func:`write_bvh`)."""
    sk = motion.skeleton
    out = ["HIERARCHY"]
    children = [[] for _ in range(sk.n_joints)]
    for j, p in enumerate(sk.parents):
        if p >= 0:
            children[p].append(j)

    # depth-first with an explicit stack (a deep hierarchy must not exhaust
    # Python's recursion limit): ("open", j, depth) writes a joint's head and
    # schedules its children, then ("close", j, depth) its End Site and brace
    stack = [("open", j, 0) for j in reversed(range(sk.n_joints)) if sk.parents[j] < 0]
    while stack:
        what, j, depth = stack.pop()
        ind = "\t" * depth
        if what == "open":
            kw = "ROOT" if sk.parents[j] < 0 else "JOINT"
            out.append(f"{ind}{kw} {sk.names[j]}")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET {' '.join(_num(v) for v in sk.offsets[j])}")
            # always a CHANNELS line ("CHANNELS 0" for a fixed joint): Blender's
            # importer is line based and takes the line after OFFSET as CHANNELS
            out.append(f"{ind}\tCHANNELS "
                       f"{' '.join([str(len(sk.channels[j]))] + list(sk.channels[j]))}")
            stack.append(("close", j, depth))
            stack.extend(("open", c, depth + 1) for c in reversed(children[j]))
        else:
            if sk.end_sites[j] is not None:
                out.append(f"{ind}\tEnd Site")
                out.append(f"{ind}\t{{")
                out.append(f"{ind}\t\tOFFSET {' '.join(_num(v) for v in sk.end_sites[j])}")
                out.append(f"{ind}\t}}")
            out.append(f"{ind}}}")
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {_num(motion.frame_time)}")
    for row in motion.values.tolist():
        out.append(" ".join(_num(v) for v in row))
    return "\n".join(out) + "\n"


def write_bvh(path, motion: Motion) -> None:
    """Write `motion` as a BVH file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
    motion : Motion
    """
    text = format_bvh(motion)
    with atomic_write(path, "w", newline="\n") as f:
        f.write(text)
