"""Recipe step "synthesise": a whole-body walk from step labels alone.

Given a label sequence (``L R L R ...``, a label file or an MLF entry),
each step model's states get durations (from a state-level alignment when
the labels are states ``L[2]`` ... as HVite ``-f`` writes them, else the
expected durations ``1 / (1 - a_ii)`` of the transition matrices, as HTS
does without duration models), and MLPG generates the statics of every
dimension -- batch over the whole sequence (HMGenS; with ``backend="htk"``
HTS's own HMGenS, given the same state durations as a state-level
alignment), or reactively through the P/C/F state queue, frame by frame.  The result is written as an HTK
parameter file of the statics and as a BVH of the corpus' skeleton.
"""
from __future__ import annotations

import os

import numpy as np

from gaitkit.errors import UsageError
from gaitkit.htk.label import Label
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import write_bvh
from gaitkit.realtime.reconstructor import corpus_windows, load_model_dir
from gaitkit.synth.hmgens import (PdfStream, durations_from_alignment,
                                  durations_from_transitions, generate)
from gaitkit.synth.mapping import state_gaussian
from gaitkit.synth.mlpg import mlpg
from gaitkit.synth.reactive import WindowMLPG

__all__ = ["synthesise_labels", "MODES"]

MODES = ("batch", "reactive")


def _segments(labels, model_set, samp_period):
    if any(lab.name.endswith("]") for lab in labels):
        return durations_from_alignment(labels, model_set, samp_period)
    unknown = sorted({lab.name for lab in labels if lab.name not in model_set})
    if unknown:
        raise UsageError(f"no model named {', '.join(unknown)}; the model set has "
                         f"{', '.join(sorted(model_set.hmms))}")
    return durations_from_transitions(labels, model_set)


def _window_file(path, window):
    from gaitkit.fileio import atomic_write

    coef = window.coefficients
    if window.left != -window.right:
        # HTS centres a window file's coefficients: pad the short side with zeros
        half = max(-window.left, window.right)
        coef = np.concatenate([np.zeros(half + window.left), coef,
                               np.zeros(half - window.right)])
    with atomic_write(path, "w") as f:
        f.write(f"{coef.size} " + " ".join(repr(float(c)) for c in coef) + "\n")


def _htk_hmgens(model_dir, segments, n_static, windows, samp, name, work):
    """HTS's HMGenS -s on the durations of `segments`; the generated statics."""
    from gaitkit.fileio import atomic_write
    from gaitkit.htk.label import AuxLabel, Transcription, write_mlf
    from gaitkit.recipe.train import Backend

    backend = Backend("htk", tools=("hmgens",))
    os.makedirs(os.path.join(work, "gen"), exist_ok=True)
    names = []
    for k, w in enumerate(windows):
        names.append(f"win{k}")
        _window_file(os.path.join(work, names[-1]), w)
    cfg = os.path.join(work, "hmgens.cfg")
    with atomic_write(cfg, "w") as f:
        f.write(f'PDFSTRSIZE  = "IntVec 1 1"\nPDFSTRORDER = "IntVec 1 {n_static}"\n'
                f'PDFSTREXT   = "StrVec 1 par"\n'
                f'WINFN       = "StrVec {len(names)} {" ".join(names)}"\n'
                f'WINDIR      = {work}\n')
    labels, frame = [], 0
    for seg in segments:
        for i, (k, dur) in enumerate(zip(seg.states, seg.durations)):
            aux = (AuxLabel(seg.name),) if i == 0 else ()
            labels.append(Label(frame * samp, (frame + dur) * samp, f"{seg.name}[{k}]", aux=aux))
            frame += dur
    mlf = os.path.join(work, "states.mlf")
    write_mlf(mlf, {f"*/{name}.rec": Transcription.from_labels(labels)})
    backend.run_command("hmgens", ["-A", "-D", "-T", "1", "-C", cfg, "-B", "-s", "-c", "0",
                           "-f", str(samp), "-H", os.path.join(model_dir, "hmmdefs"),
                           "-I", mlf, "-X", "rec", "-M", os.path.join(work, "gen"),
                           os.path.join(model_dir, "models.list"), os.path.join(work, name)],
                os.path.join(work, "hmgens.log"))
    raw = np.fromfile(os.path.join(work, "gen", name + ".par"), dtype=">f4")
    if raw.size != frame * n_static:
        raise UsageError(f"HMGenS wrote {raw.size} values, expected {frame} x {n_static}")
    return raw.reshape(frame, n_static).astype(np.float64)


def synthesise_labels(model_dir, labels, out_base, *, mode="batch", past=20, current=1,
                      future=0, backend="gaitkit", covariance=None) -> dict:
    """Generate a walk for `labels` and write ``out_base.htk`` and ``out_base.bvh``.

    Parameters
    ----------
    model_dir : str or os.PathLike
    labels : sequence of Label or of str
        Step names (``["L", "R", ...]``) or labels (model or state level).
    out_base : str or os.PathLike
        Output path without extension.
    mode : {"batch", "reactive"}
    past, current, future : int
        The state queue of the reactive mode.  Its MLPG takes the states'
        precisions as batch MLPG does, so with ``past`` and ``future`` at
        least the number of frames it reproduces the batch result.
    backend : {"gaitkit", "htk"}
        ``"htk"`` (batch only): HTS's HMGenS generates, from a state-level
        alignment with the same durations (written beside `out_base`).
    covariance : {"full", "diag"}, optional
        ``"full"``: each state's full precision block, as HMGenS uses a
        full-covariance model; ``"diag"``: the marginal variances only
        (per-dimension MLPG, as the reconstructor's default; much faster
        in the reactive mode).  Diagonal models give the same either way.
        Default: full in batch mode, diag in reactive mode.

    Returns
    -------
    dict
        Frames generated, the paths written and the durations used.
    """
    from gaitkit.htk.param import write_param

    if mode not in MODES:
        raise UsageError(f"unknown mode {mode!r} (choose batch, reactive)")
    if backend not in ("gaitkit", "htk"):
        raise UsageError(f"unknown backend {backend!r} (choose gaitkit or htk)")
    if covariance is None:
        # a full-precision window over every dimension is a wide band: the
        # reactive default is the diagonal engine
        covariance = "full" if mode == "batch" else "diag"
    if covariance not in ("full", "diag"):
        raise UsageError(f"unknown covariance {covariance!r} (choose full, diag)")
    if backend == "htk" and mode != "batch":
        raise UsageError("the HTK backend generates in batch (HMGenS); reactive is gaitkit's")
    model_set, manifest, _ = load_model_dir(model_dir)
    labels = [lab if isinstance(lab, Label) else Label(None, None, str(lab)) for lab in labels]
    if not labels:
        raise UsageError("no labels to synthesise")
    samp = int(manifest["samp_period"])
    segments = _segments(labels, model_set, samp)
    n_static = int(manifest["n_static"])
    windows = corpus_windows(manifest)
    out_base = os.fspath(out_base)
    # Per state (mean, precision) as batch MLPG takes them: a
    # full-covariance state gives its precision block ("full") or its
    # marginal inverse variances ("diag"), so the reactive result tends to
    # the batch one as P and F grow.
    gaussians = [state_gaussian(model_set[seg.name].states[k - 2])
                 for seg in segments for k in seg.states]
    any_full = any(g.is_full for g in gaussians)
    full = covariance == "full" and any_full

    def model_of(g):
        if full:
            return g.mean, (g.inv_covar if g.is_full else np.diag(1.0 / g.variance))
        return g.mean, 1.0 / (np.diag(g.covariance()) if g.is_full else g.variance)

    if backend == "htk":
        statics = _htk_hmgens(os.fspath(model_dir), segments, n_static, windows, samp,
                              os.path.basename(out_base), out_base + "_hmgens")
    elif mode == "batch" and (full or not any_full):
        gen = generate(model_set, segments, [PdfStream((0,), n_static, "par", windows)])
        statics = gen.parameters[0].astype(np.float64)
    elif mode == "batch":
        per_state = [model_of(g) for g in gaussians]
        reps = [d for seg in segments for d in seg.durations]
        statics = mlpg(np.repeat(np.stack([m for m, _ in per_state]), reps, axis=0),
                       np.repeat(np.stack([p for _, p in per_state]), reps, axis=0), windows)
    else:
        engine = WindowMLPG(windows, n_static, past, current, future,
                            covariance="full" if full else "diag")
        rows = []
        states = iter(gaussians)
        for seg in segments:
            for dur in seg.durations:
                mean, prec = model_of(next(states))
                for _ in range(dur):
                    rows.extend(engine.push(mean, prec))
        rows.extend(engine.flush())
        statics = np.asarray(rows)
    write_param(out_base + ".htk", statics.astype(np.float32), samp, "USER")
    spec = F.FeatureSpec.from_dict(manifest["features"])
    motion = F.features_to_motion(statics, spec, frame_time=float(manifest["frame_time"]),
                                  name=os.path.basename(out_base))
    write_bvh(out_base + ".bvh", motion)
    return {"frames": int(statics.shape[0]), "param": out_base + ".htk",
            "bvh": out_base + ".bvh", "mode": mode, "backend": backend,
            "covariance": covariance,
            "durations": [(s.name, list(s.states), list(s.durations)) for s in segments]}
