"""Benchmark: seconds per HERest iteration on the full-dimension walking corpus.

The corpus: ``../shared/data/bandai-walk`` (dataset-1 walks), 18 joints (all
but Spine and both Toes), exponential-map statics + HTK deltas and
accelerations = 162 dimensions, 29 takes cropped and labelled as in
``../shared/fixtures/htk/manifest.json`` (5911 frames), two step models
L/R with 5 emitting states and full covariance.  The models start from
HInit's uniform segmentation; one HERest iteration warms up, then the
median of ``--repeat`` iterations (E-step + M-step) is printed.

For scale (issue 4): HTK 3.4.1's HERest takes about 0.67 s per iteration
on this set on a 2-core machine; the target is 0.22 s or less.

Whole processes (issue 12): ``--tools`` writes the corpus as HTK files
(USER_D_A parameter files, an MLF, a 5-state full-covariance prototype,
``vFloors`` from ``gaitkit hcompv -f 0.01``) into a temporary folder and
times ``gaitkit hinit``, ``gaitkit hrest`` (from HInit's model; ``-e 0``, so
that both tools run the 20 iterations) and one
``gaitkit herest`` iteration over the corpus listed 10 times, each as a
whole process with start-up included, median of ``--proc-repeat`` runs.
When ``HTK_BIN`` names a folder with HTK 3.4.1's HInit, HRest and HERest,
the same commands are timed with HTK in the same run (alternating, so
both see the same load) and the ratios HTK / gaitkit printed.  Both tools
start HRest and HERest from the same (HTK's when present) models.

``--parity`` (with ``--tools`` and ``HTK_BIN``) also runs one HTK HERest
over the corpus listed once and prints the largest mean difference of
gaitkit's HERest from it, in global standard deviations, with gaitkit's
exact scoring and with HTK's float32 full-covariance scoring emulated
(tests/fixtures/README.md: the cause of the difference).  CPU seconds of
each process are printed next to the wall time: on a loaded machine they
are the steadier measure.

``--bytecode`` (with ``--tools``) makes the gaitkit processes load
gaitkit's modules from bytecode compiled first into the temporary folder,
as an installed package's are; without it, when ``PYTHONDONTWRITEBYTECODE``
is set (as in a checkout run that way), every process compiles them from
source first, and says so.

Usage: ``python tools/bench_herest.py [--repeat 5] [--diag] [--tools
[--proc-repeat 3] [--parity] [--bytecode]]``.  Exits 0 with a message when the corpus is absent.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

# One BLAS thread: on a shared 2-core machine OpenBLAS's threads make the
# 162 x 162 factorisations of the M-step up to 100 times slower.  Set
# OPENBLAS_NUM_THREADS yourself to override.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "..", "shared", "data", "bandai-walk")
MANIFEST = os.path.join(ROOT, "..", "shared", "fixtures", "htk", "manifest.json")


def load_corpus(all_joints=False):
    from gaitkit.htk.deltas import append_deltas
    from gaitkit.htk.param import parse_kind
    from gaitkit.mocap.bvh import read_bvh
    from gaitkit.mocap.features import extract_features, make_spec, varying_joints
    with open(MANIFEST) as f:
        manifest = json.load(f)
    takes = []
    spec = None
    for entry in manifest["files"]:
        motion = read_bvh(os.path.join(CORPUS, entry["name"] + ".bvh"))
        if spec is None:
            joints = [j for j in varying_joints(motion) if all_joints
                      or ("spine" not in j.lower() and "toe" not in j.lower())]
            spec = make_spec(motion, joints)
        feats = extract_features(motion, spec)[entry["crop_start"]:entry["crop_end"]]
        c = feats.astype(np.float32)
        x = append_deltas(c, parse_kind("USER_D_A"))
        takes.append((entry["name"], np.asarray(x, dtype=np.float32),
                      [name for _, _, name in entry["steps"]], entry["steps"]))
    return spec, takes


def initial_models(takes, dim, full, hinit_iters=0):
    from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
    from gaitkit.train.hinit import uniform_segmentation
    x_all = np.concatenate([t[1] for t in takes]).astype(np.float64)
    var_floor = 0.01 * x_all.var(axis=0)
    hmms = {}
    for name in ("L", "R"):
        states = []
        for _ in range(5):
            g = (Gaussian.full(np.zeros(dim), np.eye(dim)) if full
                 else Gaussian.diagonal(np.zeros(dim), np.ones(dim)))
            states.append(State([Stream([Mixture(1.0, g)])]))
        tm = np.zeros((7, 7))
        tm[0, 1] = 1.0
        for i in range(1, 6):
            tm[i, i], tm[i, i + 1] = 0.6, 0.4
        hmm = HMM(name, states, tm)
        segs = [x[s:e + 1] for _, x, _, steps in takes for s, e, n in steps
                if n == name and e + 1 - s >= 5]
        if hinit_iters:
            from gaitkit.train.hinit import hinit
            single = ModelSet(Options(vec_size=dim, parm_kind="USER_D_A",
                                      cov_kind="FULLC" if full else "DIAGC"), {name: hmm}, {})
            import warnings
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                res = hinit(single, name, segs, var_floor=var_floor, max_iter=hinit_iters)
            frames = sum(seg.shape[0] for seg in segs)
            worst = {}
            for w, r in res.regularised:
                n, top = worst.get(w, (0, 0.0))
                worst[w] = (n + 1, max(top, r))
            print(f"HInit {name}: {len(segs)} segments, {frames} frames, {dim} dims; "
                  f"{len(res.regularised)} regularised covariance estimate(s) over "
                  f"{res.updates + 1} updates: "
                  + (", ".join(f"{w} {n}x (lambda <= {r:g})" for w, (n, r) in worst.items())
                     or "none")
                  + f"; {len(caught)} warning(s); final average log P per segment "
                  f"{res.avg_log_probs[-1] if res.avg_log_probs else float('nan'):.3f}")
        else:
            uniform_segmentation(hmm, segs, var_floor=var_floor)
        hmms[name] = hmm
    ms = ModelSet(Options(vec_size=dim, parm_kind="USER_D_A",
                          cov_kind="FULLC" if full else "DIAGC"), hmms,
                  {"v": {"varFloor1": var_floor}})
    return ms, var_floor


def write_htk_corpus(root, takes, dim, full, samp_period, repeat_list=10):
    """The corpus as HTK files under `root` (for whole-process timing)."""
    from gaitkit.htk.param import write_param
    os.makedirs(os.path.join(root, "param"))
    paths = []
    with open(os.path.join(root, "steps.mlf"), "w") as mlf:
        mlf.write("#!MLF!#\n")
        for name, x, _, steps in takes:
            path = os.path.join("param", name + ".htk")
            write_param(os.path.join(root, path), x, samp_period, "USER_D_A")
            paths.append(path)
            mlf.write(f'"*/{name}.lab"\n')
            for s, e, label in steps:
                mlf.write(f"{s * samp_period} {e * samp_period} {label}\n")
            mlf.write(".\n")
    with open(os.path.join(root, "train.scp"), "w") as f:
        f.write("\n".join(paths) + "\n")
    with open(os.path.join(root, "train10.scp"), "w") as f:
        f.write("\n".join(paths * repeat_list) + "\n")
    with open(os.path.join(root, "models.list"), "w") as f:
        f.write("L\nR\n")
    with open(os.path.join(root, "train.cfg"), "w") as f:
        f.write("APPLYVFLOOR = T\n")
    kind = "FullC" if full else "DiagC"
    zeros = " ".join(["0.0"] * dim)
    with open(os.path.join(root, "proto"), "w") as f:
        f.write(f"~o <VecSize> {dim} <USER_D_A> <NullD> <{kind}>\n~h \"proto\"\n"
                "<BeginHMM>\n<NumStates> 7\n")
        for k in range(2, 7):
            f.write(f"<State> {k}\n<Mean> {dim}\n {zeros}\n")
            if full:
                f.write(f"<InvCovar> {dim}\n")
                for i in range(dim):
                    f.write(" " + " ".join(["1.0"] + ["0.0"] * (dim - i - 1)) + "\n")
            else:
                f.write(f"<Variance> {dim}\n " + " ".join(["1.0"] * dim) + "\n")
        f.write("<TransP> 7\n")
        for i in range(7):
            row = [0.0] * 7
            if i == 0:
                row[1] = 1.0
            elif i < 6:
                row[i], row[i + 1] = 0.6, 0.4
            f.write(" " + " ".join(f"{v:.1f}" for v in row) + "\n")
        f.write("<EndHMM>\n")


def _run(argv, cwd, env=None):
    """(wall seconds, CPU seconds, output) of one whole process."""
    import resource
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, env=env)
    seconds = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"bench_herest: {' '.join(argv)} failed:\n{proc.stdout[-2000:]}")
    return seconds, cpu, proc.stdout


def full_parity(root, takes, htk_bin):
    """Max mean error of one HERest iteration (corpus once) against HTK's,
    with gaitkit's scoring and with HTK's float32 scoring emulated."""
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.train.forward_backward import htk_full_log_likelihood
    from gaitkit.train.herest import MIN_LOG_FWD, PreparedSet, accumulate_utterance, reestimate
    from gaitkit.train.stats import Accumulators
    os.makedirs(os.path.join(root, "HTK", "hmm1_once"), exist_ok=True)
    _run([os.path.join(htk_bin, "HERest"), "-C", "train.cfg", "-I", "steps.mlf", "-H", "macros",
          "-S", "train.scp", "-H", "HTK/hrest/L", "-H", "HTK/hrest/R", "-M", "HTK/hmm1_once",
          "models.list"], root)
    j = lambda *p: os.path.join(root, *p)   # noqa: E731
    theirs = read_mmf([j("macros"), j("HTK", "hmm1_once", "L"), j("HTK", "hmm1_once", "R")])
    sd = np.concatenate([t[1] for t in takes]).astype(np.float64).std(axis=0)
    for emulate in (False, True):
        ms = read_mmf([j("macros"), j("HTK", "hrest", "L"), j("HTK", "hrest", "R")])
        prepared = PreparedSet(ms)
        acc = Accumulators.zeros(ms)
        t0 = time.perf_counter()
        for _, x, labels, _ in takes:
            x = x.astype(np.float64)
            log_pdf = None if not emulate else np.stack(
                [htk_full_log_likelihood(x, g) for g in prepared.gaussians], axis=1
            ).astype(np.float64)
            accumulate_utterance(acc, prepared, x, labels, min_log_fwd=MIN_LOG_FWD,
                                 min_log_occ=-MIN_LOG_FWD, log_pdf=log_pdf)
        reestimate(ms, acc.flush(), var_floor=ms.var_floor())
        worst, where = 0.0, None
        for name in ("L", "R"):
            for k, (a, b) in enumerate(zip(ms[name].states, theirs[name].states)):
                e = float(np.max(np.abs(a.gaussian.mean - b.gaussian.mean) / sd))
                if e > worst:
                    worst, where = e, f"model {name} state {k + 2}"
        what = "HTK's float32 scoring emulated" if emulate else "gaitkit's scoring"
        print(f"  HERest means vs HTK's (corpus once), {what}: max {worst:.3g} global sd "
              f"({where}; {time.perf_counter() - t0:.0f} s)")


def _bytecode_env(root):
    """The environment of gaitkit processes that load gaitkit's modules from
    bytecode, as an installed package does (pip compiles it): a cache
    under `root`, filled here once, whatever PYTHONDONTWRITEBYTECODE says."""
    env = dict(os.environ, PYTHONPYCACHEPREFIX=os.path.join(root, "pycache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    subprocess.run([sys.executable, "-m", "compileall", "-q", os.path.join(ROOT, "gaitkit")],
                   env=env, check=True, stdout=subprocess.DEVNULL)
    return env


def time_tools(takes, dim, full, samp_period, repeat, htk_bin, workdir=None, parity=False,
               bytecode=False):
    """Whole-process seconds of hinit/hrest/herest, gaitkit and (optionally) HTK."""
    import re
    root = tempfile.mkdtemp(prefix="bench_herest_", dir=workdir)
    try:
        write_htk_corpus(root, takes, dim, full, samp_period)
        gk = [sys.executable, "-m", "gaitkit.cli.main"]
        gk_env = _bytecode_env(root) if bytecode else None
        if bytecode:
            print("gaitkit's modules load from bytecode (--bytecode: as an installed package)")
        elif os.environ.get("PYTHONDONTWRITEBYTECODE") or sys.flags.dont_write_bytecode:
            print("PYTHONDONTWRITEBYTECODE is set: every gaitkit process compiles gaitkit's "
                  "modules from source (--bytecode times them loaded from bytecode)")
        os.makedirs(os.path.join(root, "hcompv"))
        _run(gk + ["hcompv", "-C", "train.cfg", "-f", "0.01", "-m", "-S", "train.scp",
                   "-M", "hcompv", "proto"], root)
        kind = "<FullC>" if full else "<DiagC>"
        with open(os.path.join(root, "hcompv", "vFloors")) as f:
            floors = f.read()
        with open(os.path.join(root, "macros"), "w") as f:
            f.write(f"~o <VecSize> {dim} <USER_D_A> {kind}\n{floors}")
        tools = {"gaitkit": {"hinit": gk + ["hinit"], "hrest": gk + ["hrest"],
                             "herest": gk + ["herest"]}}
        if htk_bin:
            tools["HTK"] = {t: [os.path.join(htk_bin, n)] for t, n in
                            (("hinit", "HInit"), ("hrest", "HRest"), ("herest", "HERest"))}
        common = ["-A", "-T", "1", "-C", "train.cfg", "-I", "steps.mlf", "-H", "macros"]
        # the models HRest and HERest start from: HTK's when present
        first = "HTK" if htk_bin else "gaitkit"
        for who in tools:
            for name in ("L", "R"):
                os.makedirs(os.path.join(root, who, "hinit"), exist_ok=True)
                os.makedirs(os.path.join(root, who, "hrest"), exist_ok=True)
        argvs = {
            "hinit": lambda who: common + ["-S", "train.scp", "-l", "L", "-o", "L",
                                           "-M", f"{who}/hinit", "proto"],
            # -e 0: both run HRest's 20 iterations (where each stops by
            # itself depends on float32 noise, tests/fixtures/README.md)
            "hrest": lambda who: common + ["-S", "train.scp", "-l", "L", "-e", "0",
                                           "-M", f"{who}/hrest", f"{first}/hinit/L"],
            "herest": lambda who: common + ["-S", "train10.scp", "-H", f"{first}/hrest/L",
                                            "-H", f"{first}/hrest/R", "-M", f"{who}/hmm1",
                                            "models.list"],
        }
        # inputs of hrest/herest from the first tool (untimed)
        for name in ("L", "R"):
            _run(tools[first]["hinit"] + common + ["-S", "train.scp", "-l", name, "-o", name,
                                                   "-M", f"{first}/hinit", "proto"], root)
            _run(tools[first]["hrest"] + common + ["-S", "train.scp", "-l", name,
                                                   "-M", f"{first}/hrest",
                                                   f"{first}/hinit/{name}"], root)
        for who in tools:
            os.makedirs(os.path.join(root, who, "hmm1"), exist_ok=True)
        results = {}
        for tool in ("hinit", "hrest", "herest"):
            for _ in range(repeat):
                for who in tools:
                    sec, cpu, out = _run(tools[who][tool] + argvs[tool](who), root,
                                         gk_env if who == "gaitkit" else None)
                    results.setdefault((who, tool), []).append(sec)
                    results.setdefault((who, tool, "cpu"), []).append(cpu)
                    if tool == "hrest":
                        its = re.findall(r"iter(?:ation)? (\d+)", out)
                        results[(who, "hrest iterations")] = its[-1] if its else "?"
        try:
            load = " (1-minute load average %.1f on %d cores)" % (os.getloadavg()[0],
                                                                   os.cpu_count())
        except OSError:
            load = ""
        print(f"whole processes, median of {repeat}{load}:")
        for tool in ("hinit", "hrest", "herest"):
            parts = []
            for who in tools:
                parts.append(f"{who} {statistics.median(results[(who, tool)]):.2f} s "
                             f"(CPU {statistics.median(results[(who, tool, 'cpu')]):.2f} s)")
            line = f"  {tool:7s} " + ", ".join(parts)
            if htk_bin:
                ratio = (statistics.median(results[("HTK", tool)])
                         / statistics.median(results[("gaitkit", tool)]))
                ratio_cpu = (statistics.median(results[("HTK", tool, "cpu")])
                             / statistics.median(results[("gaitkit", tool, "cpu")]))
                line += f"; HTK / gaitkit = {ratio:.2f}x wall, {ratio_cpu:.2f}x CPU"
            if tool == "hrest":
                line += " (stopped at iteration " + ", ".join(
                    f"{who} {results[(who, 'hrest iterations')]}" for who in tools) + ")"
            if tool == "herest":
                line += " (one iteration, corpus listed 10 times)"
            print(line)
        if parity and htk_bin and full:
            full_parity(root, takes, htk_bin)
        return results
    finally:
        if workdir is None:
            shutil.rmtree(root, ignore_errors=True)
        else:
            print(f"the files are kept in {root}")


def one_iteration(ms, takes, var_floor):
    from gaitkit.train.herest import collect, reestimate
    acc = collect(ms, ((name, x, labels) for name, x, labels, _ in takes))
    reestimate(ms, acc, var_floor=var_floor)
    return acc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--diag", action="store_true", help="diagonal covariance instead")
    ap.add_argument("--all-joints", action="store_true",
                    help="all 21 joints (189 dims) instead of the 18-joint set")
    ap.add_argument("--hinit", type=int, default=0, metavar="N",
                    help="initialise with HInit (uniform + N Viterbi iterations) and report "
                         "the covariance regularisation it needed")
    ap.add_argument("--tools", action="store_true",
                    help="time gaitkit hinit/hrest/herest as whole processes "
                         "(and HTK's when HTK_BIN is set)")
    ap.add_argument("--proc-repeat", type=int, default=3, metavar="N",
                    help="runs of each whole process (--tools)")
    ap.add_argument("--workdir", metavar="DIR",
                    help="keep the --tools files in a new folder under DIR")
    ap.add_argument("--bytecode", action="store_true",
                    help="with --tools: gaitkit processes load gaitkit's modules from a "
                         "bytecode cache (made first), as an installed package does, even "
                         "when PYTHONDONTWRITEBYTECODE is set")
    ap.add_argument("--parity", action="store_true",
                    help="with --tools and HTK_BIN: HERest's means against HTK's, with "
                         "gaitkit's and with HTK's float32 full-covariance scoring")
    args = ap.parse_args(argv)
    if not (os.path.isdir(CORPUS) and os.path.isfile(MANIFEST)):
        print("bench_herest: ../shared/data/bandai-walk or the HTK manifest is absent; skipped")
        return 0
    t0 = time.perf_counter()
    spec, takes = load_corpus(args.all_joints)
    dim = takes[0][1].shape[1]
    n_frames = sum(t[1].shape[0] for t in takes)
    print(f"corpus: {len(takes)} takes, {n_frames} frames, {dim} dims "
          f"({len(spec.joints)} joints), loaded in {time.perf_counter() - t0:.1f} s")
    if args.tools:
        with open(MANIFEST) as f:
            samp_period = int(json.load(f)["samp_period"])
        time_tools(takes, dim, not args.diag, samp_period, args.proc_repeat,
                   os.environ.get("HTK_BIN"), args.workdir, args.parity, args.bytecode)
        return 0
    ms, var_floor = initial_models(takes, dim, not args.diag, args.hinit)
    acc = one_iteration(ms, takes, var_floor)          # warm-up
    times, cpu = [], []
    for _ in range(args.repeat):
        t, c = time.perf_counter(), time.process_time()
        acc = one_iteration(ms, takes, var_floor)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    med = statistics.median(times)
    kind = "diagonal" if args.diag else "full"
    print(f"HERest iteration ({kind} covariance, 2 models x 5 states): median {med:.3f} s "
          f"over {args.repeat} (min {min(times):.3f}, max {max(times):.3f}); "
          f"{n_frames / med:.0f} frames/s; CPU time median {statistics.median(cpu):.3f} s; "
          f"average log prob per frame {acc.log_prob / acc.n_frames:.4f}")
    try:
        load = os.getloadavg()[0]
        print(f"(1-minute load average during the run: {load:.1f} on {os.cpu_count()} cores)")
    except OSError:
        pass
    print("HTK 3.4.1 HERest on this set (issue 4): about 0.67 s per iteration; target <= 0.22 s")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, ROOT)
    sys.exit(main())
