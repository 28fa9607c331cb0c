"""Without --workers or --scheduler nothing imports Dask.

Runs whether or not the ``cluster`` extra is installed: train, evaluate
(its rows and ``--loso``) and prepare, in one fresh interpreter, which
then says whether ``dask`` or ``distributed`` was imported.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from tiny_recipe import INPUT_JOINTS, JOINTS, OUTPUT_JOINTS, TRAIN_OVERRIDES


def test_train_evaluate_loso_and_prepare_in_process_import_no_dask(tiny, tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text("[train]\n" + "".join(f"{k} = {v}\n"
                                            for k, v in TRAIN_OVERRIDES["train"].items()))
    commands = [
        ["prepare", str(tiny.corpus / "bvh"), "-o", str(tmp_path / "corpus"), "--test-pattern",
         "*_002", "--joints", ",".join(JOINTS), "--input-joints", ",".join(INPUT_JOINTS),
         "--output-joints", ",".join(OUTPUT_JOINTS)],
        ["train", str(tmp_path / "corpus"), "-o", str(tmp_path / "models"), "--config",
         str(recipe)],
        ["evaluate", str(tiny.models), str(tiny.corpus), "--quick"],
        ["evaluate", str(tiny.models), str(tiny.corpus), "--quick", "--loso", "--styles",
         "tired", "--loso-dir", str(tmp_path / "loso"), "--config", str(recipe)],
    ]
    script = textwrap.dedent(f"""
        import sys
        from gaitkit.cli.main import cli
        for args in {commands!r}:
            try:
                cli(["-q"] + args, standalone_mode=False)
            except SystemExit as exc:
                assert not exc.code, (args, exc.code)
        print(sorted(m for m in ("dask", "distributed") if m in sys.modules))
    """)
    env = {k: v for k, v in os.environ.items() if k != "GAITKIT_SCHEDULER"}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "models" / "hmmdefs").is_file()
    assert (tmp_path / "loso" / "results.txt").is_file()
