"""Training results do not depend on the BLAS thread count (issue 12).

Each run is a separate ``gaitkit --threads N`` process started without
``OPENBLAS_NUM_THREADS`` (OpenBLAS's own default: one thread per core), so
what is tested is the limit gaitkit sets itself, after numpy is loaded.
The model is a full-covariance one (63 dims), whose Gram products and
scoring products are large enough for OpenBLAS to thread.
"""
import os
import shutil
import subprocess
import sys

from pathlib import Path

import pytest
from threadpoolctl import threadpool_info

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "tests" / "fixtures" / "train"
DIM = 63


def _full_proto(path):
    """The diagonal prototype of the fixtures turned into a full-covariance one."""
    text = (SRC / "diag" / "proto").read_text()
    ident = "".join(" " + " ".join(["1.0"] + ["0.0"] * (DIM - i - 1)) + "\n" for i in range(DIM))
    diag = f"<Variance> {DIM}\n " + " ".join(["1.0"] * DIM) + "\n"
    assert diag in text
    path.write_text(text.replace("<DiagC>", "<FullC>").replace(diag, f"<InvCovar> {DIM}\n" + ident))


def _env():
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                        "GAITKIT_THREADS")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _train(work, threads):
    """hinit -> hrest of L and R, one herest, in `work`/t<threads>; the models' bytes."""
    out = work / f"t{threads}"
    for d in ("hinit", "hrest", "hmm1"):
        (out / d).mkdir(parents=True)
    gk = [sys.executable, "-m", "gaitkit.cli.main", "--threads", str(threads)]
    common = ["-C", "config/train.cfg", "-S", "lists/train.scp", "-I", "labels/steps.mlf",
              "-H", "diag/hcompv/vFloors.full"]
    steps = []
    for name in ("L", "R"):
        steps += [["hinit", *common, "-i", "2", "-l", name, "-o", name, "-M", f"{out}/hinit",
                   "proto.full"],
                  ["hrest", *common, "-i", "2", "-l", name, "-M", f"{out}/hrest",
                   f"{out}/hinit/{name}"]]
    steps.append(["herest", *common, "-H", f"{out}/hrest/L", "-H", f"{out}/hrest/R",
                  "-M", f"{out}/hmm1", "lists/models.list"])
    for argv in steps:
        proc = subprocess.run(gk + argv, cwd=work, env=_env(), capture_output=True, text=True)
        assert proc.returncode == 0, (argv, proc.stderr)
    return [(out / "hmm1" / name).read_bytes() for name in ("L", "R")]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    work = tmp_path_factory.mktemp("threads")
    for sub in ("config", "labels", "lists", "param"):
        shutil.copytree(SRC / sub, work / sub)
    (work / "diag" / "hcompv").mkdir(parents=True)
    floors = (SRC / "diag" / "hcompv" / "vFloors").read_text()
    (work / "diag" / "hcompv" / "vFloors.full").write_text(
        f"~o <VecSize> {DIM} <USER_D_A> <FullC>\n" + floors)
    _full_proto(work / "proto.full")
    return work


def test_openblas_would_thread_here():
    """The comparison means something only where BLAS has more than one thread."""
    n = max((lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"),
            default=1)
    if os.cpu_count() < 2:
        pytest.skip("one core: BLAS cannot thread")
    proc = subprocess.run([sys.executable, "-c",
                           "import numpy, threadpoolctl; print(max(l['num_threads'] for l in "
                           "threadpoolctl.threadpool_info() if l['user_api'] == 'blas'))"],
                          env=_env(), capture_output=True, text=True, check=True)
    assert int(proc.stdout) >= 2, n


def test_models_are_bit_identical_with_one_and_two_threads(work):
    if os.cpu_count() < 2:
        pytest.skip("one core: BLAS cannot thread")
    one = _train(work, 1)
    two = _train(work, 2)
    assert one == two


def test_threads_option_reaches_blas(work):
    """`--threads 2` sets the limit of every BLAS library, also one loaded
    after the option was applied (seen by a command that prints nothing else)."""
    code = ("from gaitkit.cli.main import cli, COMMANDS; import sys, threadpoolctl, click\n"
            "COMMANDS['probe'] = ('__main__', 'probe', 'probe')\n"
            "@click.command('probe')\n"
            "def probe():\n"
            "    import scipy.linalg  # its own OpenBLAS, loaded after the limit was set\n"
            "    click.echo(sorted({l['num_threads'] for l in threadpoolctl.threadpool_info()"
            " if l['user_api'] == 'blas'}))\n"
            "cli(sys.argv[1:])\n")
    for argv, want in ((["--threads", "2", "probe"], "[2]"), (["probe"], "[1]")):
        proc = subprocess.run([sys.executable, "-c", code, *argv], env=_env(),
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == want
