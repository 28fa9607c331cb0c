"""Benchmark of the realtime decoder (gaitkit.decode.online).

For a two-model (L, R), five-state set on the alternating network
L -> R -> L ..., and each decision strategy and lag, prints

* the per-frame time of ``OnlineDecoder.push`` (median and 99th
  percentile, microseconds);
* the frame agreement of the decoded (model, state) with the offline
  Viterbi alignment using every dimension;
* the step-label accuracy: the frame decisions cut into steps (a new step
  where the model changes) scored against the reference step labels with
  HResults' alignment (%Corr, %Acc).

Parts:

(a) the HTK fixtures' 63-dimensional models (``tests/fixtures/decode``:
    diag ``hmm4`` and full ``hmm3``), the 4 held-out takes, input mask =
    the upper-body joints of that set (Spine, UpperArm_L/R: statics, deltas
    and accelerations, 27 dims);
(b) the Bandai-Namco walk (``../shared/data/bandai-walk``): a corpus made
    with ``gaitkit.recipe.prepare`` (test takes angry/giant/old/sad _002;
    USER_D_A, or USER_D when full covariances of USER_D_A do not train),
    models trained with gaitkit's HCompV/HInit/HRest/HHEd/HERest mirrors
    (3 HERest iterations), input mask = head, torso and arms (the corpus
    manifest's input mask).  Skipped when the data or the tools are absent.

(c) with ``--model-dir M --corpus C`` (e.g. the folders of
    ``python tools/evaluate_bandai.py --both-splits``): the reconstructor's
    default decoder against the paper's, per test take, with the per-frame
    time and the memory after 100,000 frames; and the bounds on the state
    agreement from the decoder's observed dimensions: the offline Viterbi
    on them, and the states inside the all-dimension alignment's own steps
    (:func:`forced_within_steps`, :func:`proportional_within_steps`).

Run from the project root::

    python tools/bench_online.py [--part a|b|all] [--cov diag|full|both] [--repeat N]
    python tools/bench_online.py --model-dir out/bandai/split-002-001/models \\
        --corpus out/bandai/split-002-001/corpus
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures" / "decode"
BANDAI = ROOT.parent / "shared" / "data" / "bandai-walk"
TEST_TAKES = ("angry_002", "giant_002", "old_002", "sad_002")
CONFIGS = (("viterbi", 0), ("filter", 0), ("filter", 2), ("filter", 5),
           ("fixed-lag", 0), ("fixed-lag", 2), ("fixed-lag", 5))


def steps_of(labels, state_nums):
    """Per-frame (label, state) decisions cut into a step sequence."""
    out = []
    prev_label, prev_state = None, None
    for lab, st in zip(labels, state_nums):
        if lab != prev_label or st < prev_state:
            out.append(lab)
        prev_label, prev_state = lab, st
    return out


def evaluate(model_set, takes, mask, *, repeat=1, title=""):
    """Rows of the table for one model set.

    takes : list of (name, frames (T, n), reference step names)
    """
    from gaitkit.decode.network import alternating
    from gaitkit.decode.online import OnlineDecoder
    from gaitkit.decode.results import Scorer
    from gaitkit.decode.viterbi import decode

    net = alternating(model_set, ("L", "R"))
    offline = {}
    rows = []
    scorer_off = Scorer(["L", "R"])
    scorer_mask = Scorer(["L", "R"])
    agree_mask = []
    for name, x, ref in takes:
        al = decode(net, x)
        offline[name] = al.states
        scorer_off.add(name, ref, al.words())
    # the offline decoder on the observed dimensions only (no delay limit)
    from gaitkit.decode.viterbi import StateScorer, viterbi
    sc_mask = StateScorer(net.pdfs, model_set.options.stream_widths, dims=mask)
    for name, x, ref in takes:
        al = viterbi(net, sc_mask.log_output(x)[:, net.state_pdf])
        agree_mask.append(al.states == offline[name])
        scorer_mask.add(name, ref, al.words())
    n_frames = sum(len(x) for _, x, _ in takes)
    rows.append(("offline, all dims", "-", 100.0, scorer_off.totals, None, None))
    rows.append(("offline, masked", "-", 100.0 * np.concatenate(agree_mask).mean(),
                 scorer_mask.totals, None, None))
    for strategy, lag in CONFIGS:
        dec = OnlineDecoder(net, dims=mask, strategy=strategy, lag=lag)
        times = []
        agree = []
        scorer = Scorer(["L", "R"])
        for name, x, ref in takes:
            xs = np.ascontiguousarray(x, dtype=np.float64)
            for r in range(repeat):
                dec.reset()
                out = []
                for v in xs:
                    t0 = time.perf_counter_ns()
                    d = dec.push(v)
                    times.append(time.perf_counter_ns() - t0)
                    if d is not None:
                        out.append(d)
                out += dec.flush()
            idx = np.array([d.index for d in out])
            agree.append(idx == offline[name])
            scorer.add(name, ref, steps_of([d.label for d in out], [d.state for d in out]))
        times = np.array(times) / 1000.0
        rows.append((strategy, str(lag), 100.0 * np.concatenate(agree).mean(), scorer.totals,
                     float(np.median(times)), float(np.percentile(times, 99))))
    print_table(title, rows, n_frames, len(mask), model_set)
    return rows


def print_table(title, rows, n_frames, n_obs, model_set):
    print(f"\n{title}")
    print(f"  {len(model_set)} models x {len(next(iter(model_set)).states)} states, "
          f"{model_set.options.vec_size} dims ({model_set.options.cov_kind}), "
          f"{n_obs} observed, {n_frames} frames")
    print(f"  {'strategy':<18s} {'lag':>3s} {'frames=offline':>14s} {'%Corr':>7s} {'%Acc':>7s}"
          f"  {'H':>3s} {'D':>3s} {'S':>3s} {'I':>3s} {'N':>3s} {'median us':>10s} {'p99 us':>8s}")
    for name, lag, agree, c, med, p99 in rows:
        t = f"{med:10.1f} {p99:8.1f}" if med is not None else f"{'':>10s} {'':>8s}"
        print(f"  {name:<18s} {lag:>3s} {agree:13.1f}% {c.percent_correct():7.2f} "
              f"{c.percent_accuracy():7.2f}  {c.hits:3d} {c.dels:3d} {c.subs:3d} {c.ins:3d} "
              f"{c.n:3d} {t}")


def part_a(covs, repeat):
    from gaitkit.htk.label import read_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.param import read_param
    ref = read_mlf(FIXTURES / "labels" / "test_ref.mlf")
    takes = []
    for t in TEST_TAKES:
        path = f"param/USER_D_A/dataset-1_walk_{t}.htk"
        x = read_param(FIXTURES / path).data.astype(np.float64)
        takes.append((t, x, [lab.name for lab in ref.lookup(path).labels]))
    # Spine, UpperArm_L, UpperArm_R: statics 0..8, deltas 21..29, accs 42..50
    mask = np.r_[0:9, 21:30, 42:51]
    files = {"diag": "diag/hmm4/hmmdefs", "full": "full/hmm3/hmmdefs"}
    for cov in covs:
        ms = read_mmf(FIXTURES / files[cov], hmm_list=["L", "R"])
        evaluate(ms, takes, mask, repeat=repeat,
                 title=f"(a) HTK fixture models, {cov} ({files[cov]}), upper-body mask")


def _gaitkit(args, cwd):
    cmd = [sys.executable, "-c", "from gaitkit.cli.main import cli; cli()", *args]
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"gaitkit {' '.join(args)} failed:\n{res.stdout}\n{res.stderr}")


def _proto(n, cov, kind="USER_D_A"):
    ckind = "DiagC" if cov == "diag" else "FullC"
    lines = [f"~o <VecSize> {n} <{kind}> <{ckind}>", '~h "proto"', "<BeginHMM>",
             "<NumStates> 7"]
    for s in range(2, 7):
        lines += [f"<State> {s}", f"<Mean> {n}", " ".join(["0.0"] * n)]
        if cov == "diag":
            lines += [f"<Variance> {n}", " ".join(["1.0"] * n)]
        else:
            lines += [f"<InvCovar> {n}"]
            lines += [" ".join(["1.0"] + ["0.0"] * (n - 1 - i)) for i in range(n)]
    lines.append("<TransP> 7")
    trans = np.zeros((7, 7))
    trans[0, 1] = 1.0
    for i in range(1, 6):
        trans[i, i], trans[i, i + 1] = 0.6, 0.4
    lines += [" ".join(f"{v:.1f}" for v in row) for row in trans]
    lines.append("<EndHMM>")
    return "\n".join(lines) + "\n"


def part_b(covs, repeat):
    if not BANDAI.is_dir():
        print(f"\n(b) skipped: {BANDAI} is absent")
        return
    try:
        from gaitkit.recipe.prepare import PrepareConfig, prepare_corpus
        from gaitkit.cli.main import COMMANDS
        import importlib
        for tool in ("hcompv", "hinit", "hrest", "hhed", "herest"):
            importlib.import_module(COMMANDS[tool][0])
    except ImportError as exc:
        print(f"\n(b) skipped: {exc}")
        return
    from gaitkit.errors import GaitkitError
    from gaitkit.htk.label import read_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.param import read_param

    def make_corpus(root, kind):
        corpus = Path(root) / kind
        manifest = prepare_corpus([BANDAI], corpus, PrepareConfig(
            test_pattern=",".join(f"*{t}" for t in TEST_TAKES), keep_going=True,
            accels=(kind == "USER_D_A")))
        ref = read_mlf(corpus / "labels" / "test_ref.mlf")
        takes = []
        for line in (corpus / "lists" / "test.scp").read_text().split():
            x = read_param(corpus / line).data.astype(np.float64)
            takes.append((Path(line).stem, x, [lab.name for lab in ref.lookup(line).labels]))
        (corpus / "empty.hed").write_text("\n")
        return corpus, manifest, takes

    with tempfile.TemporaryDirectory(prefix="bench_online_") as tmp:
        corpora = {}
        for cov in covs:
            # full covariances of the 189-dim USER_D_A corpus may not train
            # (singular); the statics + deltas corpus is tried next
            for kind in ("USER_D_A", "USER_D"):
                if kind not in corpora:
                    corpora[kind] = make_corpus(tmp, kind)
                corpus, manifest, takes = corpora[kind]
                n = manifest.vec_size
                mask = manifest.input
                d = corpus / cov
                for sub in ("hcompv", "hinit", "hrest", "hmm0", "hmm1", "hmm2", "hmm3"):
                    (d / sub).mkdir(parents=True, exist_ok=True)
                (d / "proto").write_text(_proto(n, cov, kind))
                t0 = time.perf_counter()
                try:
                    mmf, stage = _train(corpus, cov, n, kind)
                except RuntimeError as exc:
                    print(f"\n(b) {cov} {kind}: training failed: "
                          f"{str(exc).strip().splitlines()[0]} ... "
                          f"{str(exc).strip().splitlines()[-1]}")
                    continue
                print(f"\n(b) trained {cov} {kind} models in {time.perf_counter() - t0:.1f} s")
                groups = manifest.groups.input
                try:
                    ms = read_mmf(mmf, hmm_list=["L", "R"])
                    evaluate(ms, takes, mask, repeat=repeat,
                             title=f"(b) bandai-walk {kind}, {cov} ({stage}), mask = head, "
                                   f"torso, arms ({', '.join(groups)})")
                except GaitkitError as exc:
                    print(f"\n(b) {cov} {kind} ({stage}): cannot decode: {exc}")
                    continue
                break


def _train(corpus, cov, n, kind):
    """HCompV, HInit + HRest per model, HHEd, 3 x HERest (gaitkit's mirrors)."""
    d = corpus / cov
    _gaitkit(["hcompv", "-C", "config/train.cfg", "-f", "0.01", "-m", "-S",
              "lists/train.scp", "-M", f"{cov}/hcompv", f"{cov}/proto"], corpus)
    ckind = "DiagC" if cov == "diag" else "FullC"
    (d / "hcompv" / "macros").write_text(
        f"~o <VecSize> {n} <{kind}> <{ckind}>\n"
        + (d / "hcompv" / "vFloors").read_text())
    for m in ("L", "R"):
        _gaitkit(["hinit", "-C", "config/train.cfg", "-S", "lists/train.scp", "-I",
                  "labels/steps.mlf", "-H", f"{cov}/hcompv/macros", "-l", m, "-o", m,
                  "-M", f"{cov}/hinit", f"{cov}/proto"], corpus)
        _gaitkit(["hrest", "-C", "config/train.cfg", "-S", "lists/train.scp", "-I",
                  "labels/steps.mlf", "-H", f"{cov}/hcompv/macros", "-l", m, "-M",
                  f"{cov}/hrest", f"{cov}/hinit/{m}"], corpus)
    _gaitkit(["hhed", "-H", f"{cov}/hcompv/macros", "-H", f"{cov}/hrest/L", "-H",
              f"{cov}/hrest/R", "-w", f"{cov}/hmm0/hmmdefs", "empty.hed",
              "lists/models.list"], corpus)
    for i in (1, 2, 3):
        try:
            _gaitkit(["herest", "-C", "config/train.cfg", "-S", "lists/train.scp", "-I",
                      "labels/steps.mlf", "-H", f"{cov}/hmm{i - 1}/hmmdefs", "-M",
                      f"{cov}/hmm{i}", "lists/models.list"], corpus)
        except RuntimeError as exc:
            print(f"\n(b) {cov} {kind}: HERest iteration {i} failed "
                  f"({str(exc).strip().splitlines()[-1]}); using hmm{i - 1}")
            return d / f"hmm{i - 1}" / "hmmdefs", f"hmm{i - 1}"
    return d / "hmm3" / "hmmdefs", "hmm3"


def _reference_steps(net, ref_states):
    """The steps of a reference path: runs of one model instance whose
    state number never goes back.  Yields ``(start, stop, cols, first,
    last, trans)`` per step: its frames ``start:stop``, the network states
    of its model instance in state order, the positions in `cols` of the
    reference's first and last state of the step, and the model's
    emitting-state transition matrix."""
    inst, num = net.state_model_inst, np.asarray(net.state_num)
    T, start = len(ref_states), 0
    for t in range(1, T + 1):
        if t < T and inst[ref_states[t]] == inst[ref_states[start]] \
                and num[ref_states[t]] >= num[ref_states[t - 1]]:
            continue
        cols = np.flatnonzero(inst == inst[ref_states[start]])
        cols = cols[np.argsort(num[cols])]
        trans = np.asarray(net.model_set[str(net.state_model[ref_states[start]])].trans_mat,
                           dtype=np.float64)[1:-1, 1:-1]
        yield (start, t, cols, int(np.flatnonzero(cols == ref_states[start])[0]),
               int(np.flatnonzero(cols == ref_states[t - 1])[0]), trans)
        start = t


def forced_within_steps(net, log_b, ref_states):
    """The best state path inside the steps of a reference path.

    Every step of `ref_states` (a run of one model instance whose state
    number never goes back) is aligned again, left to right through its
    model's transitions, from the reference's first state of the step to
    its last, on `log_b`: the model sequence and the step boundaries are
    the reference's, only the states inside each step are decided.  The
    frames where this agrees with the reference bound what any decoder
    on the same observation could agree (with these models).

    Parameters
    ----------
    net : RecognitionNetwork
    log_b : ndarray, shape (T, n_states)
        Log output probabilities of the network states.
    ref_states : ndarray of int, shape (T,)

    Returns
    -------
    ndarray of int, shape (T,)
    """
    out = np.empty_like(ref_states)
    for start, t, cols, first, last, a in _reference_steps(net, ref_states):
        seg = ref_states[start:t]
        with np.errstate(divide="ignore"):
            log_a = np.log(a)
        lb = log_b[start:t][:, cols]
        delta = np.full(len(cols), -np.inf)
        delta[first] = lb[0, first]
        back = np.zeros((len(seg), len(cols)), dtype=np.intp)
        for u in range(1, len(seg)):
            cand = delta[:, None] + log_a
            back[u] = cand.argmax(axis=0)
            delta = cand[back[u], np.arange(len(cols))] + lb[u]
        j = last if np.isfinite(delta[last]) else int(delta.argmax())
        for u in range(len(seg) - 1, -1, -1):
            out[start + u] = cols[j]
            j = back[u, j]
    return out


def proportional_within_steps(net, ref_states):
    """The states inside the steps of a reference path, timed without the
    input: each step's frames shared among its states (from the
    reference's first of the step to its last) in proportion to their
    expected durations ``1 / (1 - a_ii)``.  Returns shape (T,) like
    :func:`forced_within_steps`."""
    out = np.empty_like(ref_states)
    for start, t, cols, first, last, a in _reference_steps(net, ref_states):
        stay = np.diag(a)[first:last + 1]
        share = np.cumsum(1.0 / np.maximum(1.0 - stay, 1e-6))
        edges = share / share[-1] * (t - start)
        pos = np.arange(t - start) + 0.5
        out[start:t] = cols[first + np.searchsorted(edges, pos)]
    return out


def part_c(model_dir, corpus_dir, repeat, memory_frames=100_000):
    """The recipe's decoder against the paper's on a trained model folder.

    Per test take: steps decided against the automatic labels, HResults
    %Corr / %Acc, frame agreement of (model, state) with the offline
    all-dimension alignment, for the reconstructor's default decoder
    (calibrated statics and causal differences, step-duration bounds,
    re-synchronising decision path) and the paper's (input statics, best
    partial path).  Then the per-frame push time of each and the memory
    of the default decoder after 1,000 and `memory_frames` frames.
    """
    import tracemalloc

    from gaitkit.decode.results import Scorer
    from gaitkit.decode.viterbi import StateScorer, decode, viterbi
    from gaitkit.htk.param import read_param
    from gaitkit.realtime.reconstructor import Reconstructor, load_model_dir, phase_features
    from gaitkit.recipe.evaluate import PAPER

    model_set, manifest, stats = load_model_dir(model_dir)
    rec = Reconstructor(model_set, manifest, train_mean=None if stats is None else stats.mean)
    paper = Reconstructor(model_set, manifest, **PAPER)
    net = rec.decoder.network
    in_static = rec.in_static
    n_static = manifest.n_static
    print(f"\n(c) {model_dir}: {len(model_set)} models, {net.n_states} network states; "
          f"default decoder observes {rec.decoder.n_dims} dims (bounds "
          f"{rec.decoder.durations}, resync {rec.options['resync']} per dim), the paper's "
          f"{paper.decoder.n_dims}")
    head = (f"  {'take':34s} {'steps':>5s} | {'default':>7s} {'%Corr':>6s} {'%Acc':>6s} "
            f"{'agree':>6s} | {'paper':>7s} {'%Corr':>6s} {'%Acc':>6s} {'agree':>6s}")
    print(head)
    totals = {k: Scorer(list(manifest.labels)) for k in ("default", "paper")}
    agree = {"default": [], "paper": []}
    times = {"default": [], "paper": []}
    frames_all = []
    # the offline Viterbi on the decoder's observed dimensions (the models'
    # own deltas there, not the causal differences), over the whole take,
    # and inside the steps of the all-dimension alignment
    bounds = {"offline": Scorer(list(manifest.labels)), "agree": [], "within": [],
              "timed": []}
    masked = StateScorer(net.pdfs, model_set.options.stream_widths, dims=rec.decoder.dims)
    for f in manifest.takes_of("test"):
        data = read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
        ref_states = decode(net, data).states
        log_b = masked.log_output(data)[:, net.state_pdf]
        off = viterbi(net, log_b)
        bounds["offline"].add(f.name, [lab for _, _, lab in f.steps], off.words())
        bounds["agree"].append(off.states == ref_states)
        bounds["within"].append(forced_within_steps(net, log_b, ref_states) == ref_states)
        bounds["timed"].append(proportional_within_steps(net, ref_states) == ref_states)
        x = data[:, in_static]
        ref = [lab for _, _, lab in f.steps]
        cells = []
        for key, r in (("default", rec), ("paper", paper)):
            obs = phase_features(r._phase_calibration.apply_all(x)) if key == "default" \
                else data[:, :n_static][:, in_static]
            dec = r.decoder
            for _ in range(repeat):
                dec.reset()
                out = []
                for v in obs:
                    t0 = time.perf_counter_ns()
                    out.append(dec.push(v))
                    times[key].append(time.perf_counter_ns() - t0)
            idx = np.array([d.index for d in out])
            steps = steps_of([d.label for d in out], [d.state for d in out])
            c = Scorer(list(manifest.labels)).add(f.name, ref, steps)
            totals[key].add(f.name, ref, steps)
            agree[key].append(idx == ref_states)
            cells.append(f"{len(steps):7d} {c.percent_correct():6.1f} {c.percent_accuracy():6.1f} "
                         f"{100 * np.mean(idx == ref_states):5.1f}%")
        frames_all.append(phase_features(x))
        print(f"  {f.name:34s} {len(ref):5d} | {cells[0]} | {cells[1]}")
    for key in ("default", "paper"):
        t = totals[key].totals
        us = np.array(times[key]) / 1000.0
        print(f"  {key:8s}: %Corr {t.percent_correct():.1f}, %Acc {t.percent_accuracy():.1f}, "
              f"frames = offline all-dims {100 * np.concatenate(agree[key]).mean():.1f}%; "
              f"push median {np.median(us):.1f} us, p99 {np.percentile(us, 99):.1f} us "
              f"({100 * np.median(us) / 33333:.2f}% of a 33 ms frame)")
    t = bounds["offline"].totals
    print(f"  offline Viterbi on the decoder's observed dims (whole take): %Corr "
          f"{t.percent_correct():.1f}, %Acc {t.percent_accuracy():.1f}, frames = offline "
          f"all-dims {100 * np.concatenate(bounds['agree']).mean():.1f}%; inside the "
          f"all-dims alignment's own steps (its model sequence and step boundaries given): "
          f"{100 * np.concatenate(bounds['within']).mean():.1f}%, and with the states timed "
          f"by their expected durations alone: "
          f"{100 * np.concatenate(bounds['timed']).mean():.1f}%")
    stream = np.concatenate(frames_all)
    dec = rec.decoder
    dec.reset()
    tracemalloc.start()
    for k in range(memory_frames):
        dec.push(stream[k % len(stream)])
        if k + 1 == 1000:
            at_1000 = tracemalloc.get_traced_memory()[0]
    at_end = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    print(f"  memory of the default decoder: {at_end - at_1000:+d} bytes after {memory_frames} "
          f"frames against 1,000 (tracemalloc)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("a", "b", "all"), default="all")
    ap.add_argument("--cov", choices=("diag", "full", "both"), default="both")
    ap.add_argument("--repeat", type=int, default=3, help="passes over each take for timing")
    ap.add_argument("--model-dir", help="(c): a gaitkit train folder (e.g. the Bandai recipe's)")
    ap.add_argument("--corpus", help="(c): its corpus folder")
    args = ap.parse_args(argv)
    if args.model_dir:
        if not args.corpus:
            ap.error("--model-dir needs --corpus")
        part_c(args.model_dir, args.corpus, args.repeat)
        return
    covs = ("diag", "full") if args.cov == "both" else (args.cov,)
    if args.part in ("a", "all"):
        part_a(covs, args.repeat)
    if args.part in ("b", "all"):
        part_b(covs, args.repeat)


if __name__ == "__main__":
    main()
