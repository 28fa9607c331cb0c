"""``gaitkit hhed``: HHEd's command line over :func:`gaitkit.htk.hhed.run`."""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.htk.hhed import HHEdOptions, run

__all__ = ["hhed", "run_hhed"]

_DOC = """HHEd: load MMFs, apply an edit script, save the model set.

\b
Usage: gaitkit hhed [options] edCmdFile hmmList
  -B        save binary
  -H mmf    load an MMF (repeatable)
  -M dir    save each MMF into dir
  -w mmf    save everything into one MMF
  -A -C cf -D -S f -T N -V   as in HTK

With an empty edit script the MMFs are merged and saved exactly as
HHEd does.  Edit commands: MU (mixture splitting, e.g.
"MU 2 {*.state[2-4].mix}"); the others (TI, CL, TB, ...) are refused.
"""


def run_hhed(argv, out=None) -> int:
    """Run HHEd with HTK's command line `argv` (without the tool name)."""
    return run(HHEdOptions.from_argv(argv), out)


@htk_command("hhed", "HHEd", _DOC)
def hhed(argv):
    run_hhed(argv)
