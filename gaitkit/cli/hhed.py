"""``gaitkit hhed``: HHEd's command line over :mod:`gaitkit.htk.hhed`."""
from __future__ import annotations

import click

from gaitkit.cli.htkargs import htk_command
from gaitkit.htk.args import Switch, parse
from gaitkit.errors import UsageError

__all__ = ["hhed", "SWITCHES"]

SWITCHES = (
    Switch("B", help="save the models in binary"),
    Switch("H", (str,), repeat=True, help="load this MMF (several allowed)"),
    Switch("M", (str,), help="save each MMF into this folder"),
    Switch("w", (str,), help="save the whole model set into this one MMF"),
)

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


def _config(paths):
    from gaitkit.htk.config import Config, read_config
    return read_config(paths, tool="HHED") if paths else Config(tool="HHED")


@htk_command("hhed", "HHEd", _DOC)
def hhed(argv):
    from gaitkit.htk.hhed import run_hhed

    args = parse("HHEd", argv, SWITCHES, min_positional=2, max_positional=2,
                 usage="hhed [options] edCmdFile hmmList")
    if "S" in args:
        raise UsageError("HHEd: -S is not used by HHEd")
    if "V" in args:
        click.echo("gaitkit HHEd (HTK 3.4.1 / HTS 2.3 compatible model files)")
        return
    if "A" in args:
        click.echo("HHEd " + " ".join(args.argv) + " ")
    config = _config(args.configs)
    binary = "B" in args or bool(config.get_bool("SAVEBINARY", False, module="HMODEL"))
    if "D" in args:
        click.echo(config.format(), nl=False)
    edit_script, hmm_list = args.positional
    log = click.echo if args.trace > 0 else None
    run_hhed(args.get("H", []), edit_script, hmm_list, out_file=args.get("w"),
             out_dir=args.get("M"), binary=binary, log=log)
    if "D" in args:
        click.echo(config.format(), nl=False)
