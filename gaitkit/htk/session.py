"""What every HTK tool mirror's run shares: configuration, trace output, data and labels.

A :class:`Session` holds one run's configuration (``-C``) and writes its
trace the way HTK's tools do (the ``-A`` command line and the ``-D``
configuration table first, the table again at the end).  :func:`data_files`
lists the data of a run (``-S`` scripts, then the command line),
:func:`frames_of` reads one entry's frames, and :class:`LabelSource` finds
its labels through ``-I`` MLFs, a ``-L`` directory and a ``-X`` extension.
"""
from __future__ import annotations

import sys

from gaitkit.htk.config import read_config
from gaitkit.htk.label import find_labels, read_mlf
from gaitkit.htk.param import read_param
from gaitkit.htk.script import parse_extended_name, read_script, select_frames

__all__ = ["Session", "data_files", "frames_of", "LabelSource"]


class Session:
    """A tool's run: its options' standard switches, configuration and trace output.

    Parameters
    ----------
    options : ToolOptions
        The run's options (``TOOL``, ``configs``, ``trace``, ``-A``, ``-D``).
    out : file, optional
        Where the trace goes (standard output).
    """

    def __init__(self, options, out=None):
        self.tool = options.TOOL
        self.options = options
        self.out = out or sys.stdout
        self.config = (read_config(list(options.configs), tool=self.tool.upper())
                       if options.configs else None)
        self.trace = options.trace
        if options.echo_command:
            self.say(options.echo_line())
        if options.show_config:
            self.write(self._config_table())

    def _config_table(self):
        if self.config is None:
            return "\nNo HTK Configuration Parameters Set\n\n"
        return self.config.format()

    def finish(self):
        """End of the run: ``-D`` prints the configuration again."""
        if self.options.show_config:
            self.write(self._config_table())

    def say(self, line=""):
        self.out.write(line + "\n")
        self.out.flush()

    def write(self, text):
        self.out.write(text)
        self.out.flush()

    def get_bool(self, key, default):
        return default if self.config is None else self.config.get_bool(key, default)

    def get_float(self, key, default):
        return default if self.config is None else self.config.get_float(key, default)

    def get_str(self, key, default):
        return default if self.config is None else self.config.get_str(key, default)


def data_files(scripts, files=()) -> list:
    """Script entries of the data: the `scripts` (``-S``) files' then `files`.

    Returns
    -------
    list of ScriptEntry
    """
    entries = []
    for path in scripts:
        entries.extend(read_script(path))
    for text in files:
        entries.append(parse_extended_name(text))
    return entries


def frames_of(entry):
    """The frames of a script entry as float32 (T, n), and its sample period (100 ns)."""
    pf = read_param(entry.physical)
    data = select_frames(pf.data, entry.start, entry.end, path=entry.physical)
    return data, pf.header.samp_period


class LabelSource:
    """HTK's label lookup for data files: ``-I`` MLFs, ``-L`` dir, ``-X`` ext.

    Parameters
    ----------
    mlfs : sequence of str
        MLF paths, read now.
    label_dir : str, optional
    label_ext : str, optional
        Default ``"lab"``.
    """

    def __init__(self, mlfs=(), label_dir=None, label_ext=None):
        self.mlfs = [read_mlf(p) for p in mlfs]
        self.label_dir = label_dir
        self.label_ext = label_ext or "lab"

    def transcription(self, entry):
        """The labels of a script entry (found by its logical name)."""
        return find_labels(entry.logical, mlfs=self.mlfs, label_dir=self.label_dir,
                           label_ext=self.label_ext)
