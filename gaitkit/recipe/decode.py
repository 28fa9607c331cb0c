"""Recipe step "decode": step labels of a corpus' takes, offline or online.

``strategy="offline"`` is HVite's Viterbi decoding over all dimensions (or
the masked ones) -- with ``backend="htk"`` HTK's own HParse and HVite run
it on the corpus' grammar; ``"viterbi"``, ``"filter"`` and ``"fixed-lag"``
run the realtime decoder frame by frame on the observed dimensions only.  The
result is an MLF (as HVite ``-i`` writes it), frame agreement of the
decoded states with the offline full-dimension alignment, and HResults'
step accuracy against the corpus' reference labels.
"""
from __future__ import annotations

import os
import time

import numpy as np

from gaitkit.decode.network import alternating, free_loop
from gaitkit.decode.online import OnlineDecoder
from gaitkit.decode.results import Scorer
from gaitkit.decode.viterbi import StateScorer, viterbi
from gaitkit.decode.viterbi import decode as viterbi_decode
from gaitkit.errors import UsageError
from gaitkit.htk.label import Label, Transcription, write_mlf
from gaitkit.realtime.reconstructor import load_model_dir
from gaitkit.synth.mapping import stacked_dims

__all__ = ["STRATEGIES", "decode_corpus", "runs_to_labels"]

STRATEGIES = ("offline", "viterbi", "filter", "fixed-lag")


def runs_to_labels(models, states, samp_period):
    """Step labels from per-frame (model, state) decisions.

    A new step starts where the model changes, or where the state number
    goes back (a model followed by itself).

    Returns
    -------
    list of Label
    """
    labels, start = [], 0
    n = len(models)
    for t in range(1, n + 1):
        if t == n or models[t] != models[start] or states[t] < states[t - 1]:
            labels.append(Label(start * samp_period, t * samp_period, models[start]))
            start = t
    return labels


NETWORKS = ("alternating", "free-loop", "grammar")


def _network(model_set, labels, kind, corpus_dir=None, manifest=None):
    if kind == "alternating":
        return alternating(model_set, labels)
    if kind == "free-loop":
        return free_loop(model_set, labels)
    if kind == "grammar":
        from gaitkit.decode.network import from_lattice
        from gaitkit.htk.grammar import compile_grammar, read_grammar
        from gaitkit.htk.dictionary import read_dict
        lists = manifest["lists"]
        lattice = compile_grammar(read_grammar(os.path.join(corpus_dir, lists["grammar"])))
        return from_lattice(lattice, read_dict(os.path.join(corpus_dir, lists["dict"])),
                            model_set)
    raise UsageError(f"unknown network {kind!r} (choose {', '.join(NETWORKS)})")


def _htk_offline(model_dir, corpus_dir, manifest, files, work):
    """HParse + HVite -f on the corpus grammar; per take (models, states) per frame."""
    from gaitkit.htk.label import read_mlf
    from gaitkit.recipe.train import Backend

    backend = Backend("htk", tools=("hparse", "hvite"))
    os.makedirs(work, exist_ok=True)
    lists = manifest["lists"]
    wdnet = os.path.join(work, "wdnet")
    backend.run_command("hparse", ["-A", "-D", "-T", "1", os.path.join(corpus_dir, lists["grammar"]),
                           wdnet], os.path.join(work, "hparse.log"))
    scp = os.path.join(work, "decode.scp")
    from gaitkit.fileio import atomic_write
    with atomic_write(scp, "w") as fh:
        fh.write("".join(os.path.abspath(os.path.join(corpus_dir, f["param"])) + "\n"
                         for f in files))
    out = os.path.join(work, "states.mlf")
    backend.run_command("hvite", ["-A", "-D", "-T", "1", "-f", "-H", os.path.join(model_dir, "hmmdefs"),
                          "-S", scp, "-i", out, "-w", wdnet,
                          os.path.join(corpus_dir, lists["dict"]),
                          os.path.join(model_dir, "models.list")],
                os.path.join(work, "hvite.log"))
    mlf = read_mlf(out)
    samp = int(manifest["samp_period"])
    result = {}
    for f in files:
        trans = mlf.lookup(os.path.abspath(os.path.join(corpus_dir, f["param"])), "rec")
        models, states = [], []
        for lab in trans.labels:
            name, _, k = lab.name.partition("[")
            n = int(round((lab.end - lab.start) / samp))
            models += [name] * n
            states += [int(k.rstrip("]"))] * n
        result[f["name"]] = (models, np.asarray(states))
    return result


def decode_corpus(model_dir, corpus_dir, *, split="test", strategy="viterbi", lag=0,
                  mask="input", network="alternating", out_mlf=None, backend="gaitkit",
                  work_dir=None) -> dict:
    """Decode the takes of a corpus split (module doc).

    Parameters
    ----------
    model_dir, corpus_dir : str or os.PathLike
    split : {"test", "train", "all"}
    strategy : {"offline", "viterbi", "filter", "fixed-lag"}
    lag : int
        Frames of delay for ``"fixed-lag"``.
    mask : {"input", "all"}
        Observed dimensions: the input statics (head, torso, arms) or every
        dimension of the model vectors.
    network : {"alternating", "free-loop", "grammar"}
        The corpus' HParse grammar (``lists/grammar``) is HVite's network.
    out_mlf : str or os.PathLike, optional
        Where to write the decoded steps.
    backend : {"gaitkit", "htk"}
        ``"htk"`` (offline only): HTK's HParse and HVite decode all
        dimensions on the corpus grammar.
    work_dir : str or os.PathLike, optional
        Where the HTK backend keeps its files (default ``model_dir/decode``).

    Returns
    -------
    dict
        Per take and overall: frame agreement of (model, state) with the
        offline full-dimension alignment, %Correct / %Accuracy of the steps,
        per-frame decoding time (median, p99 in microseconds).
    """
    from gaitkit.htk.param import read_param

    if strategy not in STRATEGIES:
        raise UsageError(f"unknown strategy {strategy!r} (choose {', '.join(STRATEGIES)})")
    if mask not in ("input", "all"):
        raise UsageError(f"mask must be 'input' or 'all', got {mask!r}")
    if backend not in ("gaitkit", "htk"):
        raise UsageError(f"unknown backend {backend!r} (choose gaitkit or htk)")
    if backend == "htk" and (strategy != "offline" or mask != "all"):
        raise UsageError("the HTK backend decodes offline on all dimensions "
                         "(strategy 'offline', mask 'all'); HTK has no online decoder")
    model_set, manifest, _ = load_model_dir(model_dir)
    corpus_dir = os.fspath(corpus_dir)
    files = [f for f in manifest["files"] if split == "all" or f["split"] == split]
    if not files:
        raise UsageError(f"{corpus_dir}: no takes in the {split!r} split")
    labels = list(manifest["labels"])
    net = _network(model_set, labels, network, corpus_dir, manifest)
    htk_paths = None
    if backend == "htk":
        htk_paths = _htk_offline(os.fspath(model_dir), corpus_dir, manifest, files,
                                 os.fspath(work_dir or os.path.join(model_dir, "decode")))
    dims = None
    if mask == "input":
        dims = stacked_dims(manifest["mask"]["input_static"], int(manifest["n_static"]), 1)
    samp = int(manifest["samp_period"])
    scorer = Scorer(labels)
    scorer_masked = None
    if strategy == "offline" and dims is not None:
        scorer_masked = StateScorer(net.pdfs, model_set.options.stream_widths, dims=dims)
    entries, takes, times = {}, [], []
    agree_total = frames_total = 0
    for f in files:
        data = read_param(os.path.join(corpus_dir, f["param"])).data.astype(np.float64)
        t_ref = time.perf_counter()
        ref_path = viterbi_decode(net, data)
        t_ref = (time.perf_counter() - t_ref) / data.shape[0]
        ref_models = [str(net.state_model[j]) for j in ref_path.states]
        ref_states = np.asarray(net.state_num)[ref_path.states]
        if htk_paths is not None:
            models, states = htk_paths[f["name"]]
            if len(models) != data.shape[0]:
                raise UsageError(f"HVite's alignment of {f['name']} has {len(models)} frames, "
                                 f"the file {data.shape[0]}")
            times.append(np.full(data.shape[0], np.nan))
        elif strategy == "offline":
            if dims is None:
                path, per_frame = ref_path, t_ref
            else:
                t0 = time.perf_counter()
                path = viterbi(net, scorer_masked.log_output(data)[:, net.state_pdf])
                per_frame = (time.perf_counter() - t0) / data.shape[0]
            times.append(np.full(data.shape[0], per_frame))
            models = [str(net.state_model[j]) for j in path.states]
            states = np.asarray(net.state_num)[path.states]
        else:
            dec = OnlineDecoder(net, dims=dims, strategy=strategy, lag=lag)
            models, states = [""] * data.shape[0], np.zeros(data.shape[0], dtype=np.intp)
            per = np.empty(data.shape[0])
            for t in range(data.shape[0]):
                t0 = time.perf_counter()
                d = dec.push(data[t])
                per[t] = time.perf_counter() - t0
                if d is not None:
                    models[d.frame], states[d.frame] = d.label, d.state
            for d in dec.flush():
                models[d.frame], states[d.frame] = d.label, d.state
            times.append(per)
        agree = int(np.sum([(a == b) and (s == r) for a, b, s, r in
                            zip(models, ref_models, states, ref_states)]))
        agree_total += agree
        frames_total += data.shape[0]
        rec = runs_to_labels(models, states, samp)
        ref = [lab for _, _, lab in f["steps"]]
        counts = scorer.add(f["name"], ref, [lab.name for lab in rec])
        entries[f"{f['param'].rsplit('.', 1)[0]}.rec"] = Transcription.from_labels(rec)
        takes.append({"name": f["name"], "frames": int(data.shape[0]),
                      "frame_agreement": agree / data.shape[0],
                      "steps_ref": len(ref), "steps_rec": len(rec),
                      "hits": counts.hits, "errors": counts.errors})
    if out_mlf is not None:
        write_mlf(out_mlf, entries)
    us = np.concatenate(times) * 1e6
    tot = scorer.totals
    return {"strategy": strategy, "lag": lag, "mask": mask, "network": network,
            "backend": backend,
            "takes": takes, "frame_agreement": agree_total / frames_total,
            "percent_correct": tot.percent_correct(), "percent_accuracy": tot.percent_accuracy(),
            "median_us": float(np.nanmedian(us)) if np.isfinite(us).any() else None,
            "p99_us": float(np.nanpercentile(us, 99)) if np.isfinite(us).any() else None}

