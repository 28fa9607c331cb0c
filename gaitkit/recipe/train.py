"""Recipe step "train": HCompV -> HInit -> HRest -> HHEd -> HERest x N.

Each stage is a tool mirror's typed options (those of the reference set's
``commands.sh``) handed to a *backend*: gaitkit's library functions (in
process, :data:`GAITKIT_TOOLS`) or, with ``backend="htk"``, HTK's own tools
found on ``PATH`` or in ``$HTK_BIN``, run with the options' command line.
gaitkit's later steps read the resulting MMF either way, so the two can be
cross-checked.

The model folder's layout is :class:`gaitkit.corpus.ModelDir`'s: the
prototype, every stage with its log (``hcompv/ hinit/ hrest/ hmm0/
hmm1/ ...``), the final ``hmmdefs``, ``models.list``, the corpus'
``manifest.json``, ``train_stats.json`` and ``recipe.json``.

With ``mixtures = [1, 2, 4]`` the single-Gaussian models are grown as HTK
recipes grow them: HHEd ``MU 2 {*.state[2-N].mix}`` then
``mixture_iterations`` HERest passes, then ``MU 4`` and HERest again, each
round in its own folder (``mix2/``, ``mix4/``), built under a temporary
name and renamed when complete.  The manifest's ``rounds`` record every
round's model and log probability per frame, and which one is final.

Each stage records what it was run with (``.stamps/<stage>.json``): its
command, settings and the SHA-256 of its input files (parameter files,
labels, the models it starts from).  A rerun skips a stage whose record
is unchanged and whose outputs exist, whatever the files' times.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import os
import shutil
import subprocess
import time

import numpy as np

from gaitkit.blas import current_threads
from gaitkit.corpus.manifest import Manifest
from gaitkit.corpus.modeldir import ModelDir, Round, TrainStats
from gaitkit.decode import hvite, results
from gaitkit.decode.hvite import HViteOptions
from gaitkit.decode.results import HResultsOptions
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.fileio import atomic_write, read_text_or_none
from gaitkit.htk import hhed
from gaitkit.htk.args import beam_triple
from gaitkit.htk.hhed import HHEdOptions
from gaitkit.htk.hmmlist import write_hmm_list
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import read_param
from gaitkit.recipe.cluster import InProcessEngine
from gaitkit.recipe.config import config_digest, load_config
from gaitkit.recipe.tune import SHRINKAGE_GRID, TUNING_KEYS, choose_shrinkage
from gaitkit.synth import hmgens
from gaitkit.synth.hmgens import HMGenSOptions
from gaitkit.train import hcompv, herest, hinit, hrest
from gaitkit.train.hcompv import HCompVOptions
from gaitkit.train.herest import HERestOptions
from gaitkit.train.hinit import HInitOptions
from gaitkit.train.hrest import HRestOptions
from gaitkit.train.mixture import MINMIX
from gaitkit.train.shards import DEFAULT_SHARD_FRAMES, sharded_e_step
from gaitkit.warnlog import WarningLog

__all__ = ["train_models", "write_proto", "find_htk_tool", "Backend", "TRAIN_STAGES",
           "GAITKIT_TOOLS", "run_htk_command", "mixture_iterations", "mixture_edit"]

TRAIN_STAGES = ("hcompv", "hinit", "hrest", "hmm0", "herest")
_HTK_NAMES = {"hcompv": "HCompV", "hinit": "HInit", "hrest": "HRest", "hhed": "HHEd",
              "herest": "HERest", "hvite": "HVite", "hmgens": "HMGenS", "hresults": "HResults",
              "hparse": "HParse"}


def find_htk_tool(tool: str) -> str:
    """The path of an HTK tool (``HERest``...) in ``$HTK_BIN`` or on ``PATH``.

    Raises
    ------
    UsageError
        When it cannot be found, saying where it was looked for.
    """
    name = _HTK_NAMES.get(tool, tool)
    where = os.environ.get("HTK_BIN")
    if where:
        cand = os.path.join(where, name)
        if os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    found = shutil.which(name)
    if found:
        return found
    raise UsageError(f"HTK's {name} was not found "
                     f"({'in HTK_BIN=' + where + ' or ' if where else ''}on PATH); install HTK "
                     f"or use the gaitkit backend")


#: The gaitkit backend: each tool mirror's options type and its library function.
GAITKIT_TOOLS = {
    HCompVOptions: hcompv.run,
    HInitOptions: hinit.run,
    HRestOptions: hrest.run,
    HHEdOptions: hhed.run,
    HERestOptions: herest.run,
    HViteOptions: hvite.run,
    HResultsOptions: results.run,
    HMGenSOptions: hmgens.run,
}


def run_htk_command(tool: str, argv: list, log_path) -> None:
    """Run HTK's `tool` with the command line `argv`, its output going to `log_path`.

    Raises
    ------
    UsageError
        HTK's tool is not found.
    GaitkitError
        The tool failed; the message names the log.
    """
    with atomic_write(log_path, "w") as log:
        proc = subprocess.run([find_htk_tool(tool)] + list(argv), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
        log.write(proc.stdout)
    if proc.returncode != 0:
        raise GaitkitError(f"{_HTK_NAMES.get(tool, tool)} failed (exit {proc.returncode}); "
                           f"see {log_path}")


class Backend:
    """Runs HTK tools: gaitkit's library mirrors in process, or HTK's own programs.

    Parameters
    ----------
    name : {"gaitkit", "htk"}
    tools : sequence of str
        The tools the caller will run; with ``"htk"`` each must be found
        now, so a missing HTK is reported before any work is done.
    e_step : callable, optional
        The gaitkit backend's HERest E-step (see :func:`gaitkit.train.herest.run`).
    """

    def __init__(self, name="gaitkit", tools=("hcompv", "hinit", "hrest", "hhed", "herest"),
                 *, e_step=None):
        if name not in ("gaitkit", "htk"):
            raise UsageError(f"unknown backend {name!r} (choose gaitkit or htk)")
        self.name = name
        self.runners = dict(GAITKIT_TOOLS)
        if e_step is not None:
            # HERest's E-step elsewhere (fixed shards on an engine)
            self.runners[HERestOptions] = functools.partial(herest.run, e_step=e_step)
        if name == "htk":
            for tool in tools:
                find_htk_tool(tool)

    def run(self, options, log_path) -> None:
        """Run the tool of `options` (an HTK tool mirror's options), its output going to
        `log_path`.

        The gaitkit backend calls the tool's library function with `options`;
        the HTK backend runs HTK's program with ``options.to_argv()``.

        Raises
        ------
        GaitkitError
            The tool failed (HTK backend: the message names the log).
        """
        if self.name == "htk":
            run_htk_command(options.TOOL.lower(), options.to_argv(), log_path)
            return
        runner = self.runners.get(type(options))
        if runner is None:
            raise UsageError(f"gaitkit has no mirror taking {type(options).__name__}")
        out = io.StringIO()
        caught = WarningLog()       # every warning in the log, one line per kind shown
        try:
            with caught:
                runner(options, out=out)
        finally:
            with atomic_write(log_path, "w") as log:
                log.write(out.getvalue() + caught.text())
        caught.reissue(see=log_path)

    def run_command(self, tool: str, argv: list, log_path) -> None:
        """Run HTK's `tool` with the command line `argv` (HTK backend only).

        For the steps only HTK's tools do (``HParse``; HVite and HMGenS as
        the decode and synthesise steps' cross-checks).
        """
        if self.name != "htk":
            raise UsageError(f"{_HTK_NAMES.get(tool, tool)} command lines run with the HTK "
                             "backend only; the gaitkit backend takes the tool's options")
        run_htk_command(tool, argv, log_path)


def write_proto(path, vec_size: int, parm_kind: str, n_emitting: int = 5,
                covariance: str = "full", stay: float = 0.6) -> None:
    """The prototype HMM: zero means, unit (co)variances, left-to-right.

    Parameters
    ----------
    path : str or os.PathLike
    vec_size : int
    parm_kind : str
        E.g. ``"USER_D_A"``.
    n_emitting : int
        Emitting states (HTK's ``<NumStates>`` is this + 2).
    covariance : {"full", "diag"}
    stay : float
        Self-loop probability of each emitting state (the rest goes to
        the next state).
    """
    if n_emitting < 1:
        raise UsageError(f"a model needs at least one emitting state, got {n_emitting}")
    if not 0.0 < stay < 1.0:
        raise UsageError(f"the self-loop probability must be in (0, 1), got {stay}")
    n = n_emitting + 2
    cov = "FullC" if covariance == "full" else "DiagC"
    zeros = " " + " ".join(["0.0"] * vec_size)
    lines = [f"~o <VecSize> {vec_size} <{parm_kind}> <NullD> <{cov}>", '~h "proto"',
             "<BeginHMM>", f"<NumStates> {n}"]
    for s in range(2, n):
        lines += [f"<State> {s}", f"<Mean> {vec_size}", zeros]
        if covariance == "full":
            lines.append(f"<InvCovar> {vec_size}")
            for i in range(vec_size):
                lines.append(" " + " ".join(["1.0" if j == i else "0.0"
                                             for j in range(i, vec_size)]))
        else:
            lines += [f"<Variance> {vec_size}", " " + " ".join(["1.0"] * vec_size)]
    trans = np.zeros((n, n))
    trans[0, 1] = 1.0
    for i in range(1, n - 1):
        trans[i, i], trans[i, i + 1] = stay, 1.0 - stay
    lines.append(f"<TransP> {n}")
    lines += [" " + " ".join(f"{v:.1f}" if v in (0.0, 1.0) else f"{v:g}" for v in row)
              for row in trans]
    lines.append("<EndHMM>")
    with atomic_write(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _file_digest(paths, cache=None):
    """What a stage's input files hold: per file its name and the SHA-256 of its bytes.

    Content, not place or time: a corpus prepared again into byte-identical
    files (new mtimes), or moved, keeps its models.  A missing file is
    ``(name, None)``.  `cache` (a dict) keeps the digests of one run, keyed
    by path, size, mtime and inode, so the parameter files that every HInit,
    HRest and HERest stage reads are hashed once.
    """
    parts = []
    for p in paths:
        name = os.path.basename(p)
        try:
            st = os.stat(p)
        except FileNotFoundError:
            parts.append((name, None))
            continue
        seen = (os.path.abspath(p), st.st_size, st.st_mtime_ns, st.st_ino)
        digest = cache.get(seen) if cache is not None else None
        if digest is None:
            h = hashlib.sha256()
            with open(p, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            digest = h.hexdigest()
            if cache is not None:
                cache[seen] = digest
        parts.append((name, digest))
    return parts


class _Stages:
    """Skip stages whose inputs (by content) and settings are unchanged."""

    def __init__(self, model_dir: ModelDir, force=False):
        self.folder = model_dir
        self.force = force
        self._digests = {}

    def key(self, stage, argv, inputs):
        return config_digest(stage, argv, _file_digest(inputs, self._digests))

    def done(self, stage, key, outputs):
        if self.force:
            return False
        path = self.folder.stamp(stage)
        try:
            with open(path, encoding="utf-8") as f:
                old = json.load(f)
        except (FileNotFoundError, json.JSONDecodeError):
            return False
        return old.get("key") == key and all(os.path.exists(o) for o in outputs)

    def mark(self, stage, key, seconds, engine="in process"):
        with atomic_write(self.folder.stamp(stage), "w") as f:
            json.dump({"key": key, "seconds": round(seconds, 3), "engine": engine}, f)


def _train_stats(corpus_dir, files) -> TrainStats:
    total, s1, s2 = 0, None, None
    for f in files:
        data = read_param(os.path.join(corpus_dir, f.param)).data.astype(np.float64)
        s1 = data.sum(0) if s1 is None else s1 + data.sum(0)
        s2 = (data ** 2).sum(0) if s2 is None else s2 + (data ** 2).sum(0)
        total += data.shape[0]
    mean = s1 / total
    return TrainStats(int(total), mean, np.sqrt(np.maximum(s2 / total - mean ** 2, 0.0)))


#: The mapping's shrinkage when there is one training take (nothing to leave
#: out): what leave-one-take-out chose on both Bandai-Namco splits (1, with
#: the input's causal differences).
ONE_TAKE_SHRINKAGE = 1.0


def _tune_stage(mmf_path, manifest, corpus_dir, train_stats, report):
    """The mapping's shrinkage by leave-one-take-out (:mod:`gaitkit.recipe.tune`);
    with one training take :data:`ONE_TAKE_SHRINKAGE` and the causal
    differences, not cross-validated (and said so); None for diagonal models."""
    model_set = read_mmf([mmf_path])
    n_train = len(manifest.takes_of("train"))
    # a defunct mixture component (weight <= MINMIX, as HERest leaves one that
    # lost its occupancy) keeps a placeholder diagonal Gaussian: it is no part
    # of the mapping
    full = all(m.gaussian.is_full for h in model_set for st in h.states
               for sm in st.streams for m in sm.mixtures if m.weight > MINMIX)
    if not full:
        report["tune"] = "not run (needs full covariances)"
        return None
    if n_train < 2:
        # nothing to leave out: the choice leave-one-take-out made on both
        # Bandai splits (15 takes each), not the exact mapping, which
        # overfits most when the training data is one take
        report["tune"] = 0.0
        report["tune_note"] = "one training take: not cross-validated, the Bandai splits' choice"
        return {"shrinkage": ONE_TAKE_SHRINKAGE,
                "input_deltas": "causal" if manifest.vec_size // manifest.n_static >= 2
                else False, "delay_frames": 0,
                "criterion": "not cross-validated (one training take): the shrinkage and "
                             "input deltas leave-one-take-out chose on both Bandai splits",
                "table": [], "takes": [f.name for f in manifest.takes_of("train")]}
    t0 = time.perf_counter()
    tuning = choose_shrinkage(model_set, manifest, corpus_dir,
                              train_mean=train_stats.mean)
    report["tune"] = round(time.perf_counter() - t0, 3)
    return tuning


def _run_model_jobs(backend_name, jobs):
    """One task of the HInit/HRest stage: a model's pending tool runs, in order.

    Returns the seconds each took.  Runs on an engine's worker, which reads
    and writes the model folder's paths (visible to every worker, as
    HTK's tools need them).
    """
    backend = Backend(backend_name, tools=())
    seconds = []
    for options, log in jobs:
        t0 = time.perf_counter()
        backend.run(options, log)
        seconds.append(time.perf_counter() - t0)
    return seconds


# -- the mixture rounds (mixtures = [1, 2, 4]) ------------------------------
def mixture_iterations(train_config: dict) -> int:
    """HERest iterations after each ``MU`` (``mixture_iterations``; -1 = as
    ``herest_iterations``)."""
    n = int(train_config["mixture_iterations"])
    return int(train_config["herest_iterations"]) if n < 0 else n


def mixture_edit(mixtures: int, n_emitting: int) -> str:
    """HHEd's edit script of a round: ``MU n {*.state[2-N].mix}`` (every
    emitting state of every model)."""
    return f"MU {int(mixtures)} {{*.state[2-{int(n_emitting) + 1}].mix}}\n"


def _log_prob_per_frame(log_path):
    """HERest's "average log prob per frame" of a log, or None."""
    for line in (read_text_or_none(log_path) or "").splitlines():
        if "average log prob per frame" in line.lower():
            try:
                return float(line.split("=")[-1].split()[0])
            except ValueError:
                return None
    return None


def _remove_tree(path):
    if os.path.isdir(path):
        shutil.rmtree(path)


def _mixture_rounds(folder, stages, backend, train_config, *, first_model, std, herest_kw,
                    inputs, report, tick, engine_name):
    """Grow the single-Gaussian models `first_model` into the recipe's mixture rounds.

    Each count of ``mixtures`` after the first 1 is one round: HHEd's
    ``MU n`` of the previous round's model set, then the round's HERest
    iterations, with the options of the single-Gaussian HERest
    (`herest_kw`).  A round is built in ``.mix<n>.partial/`` and renamed to
    ``mix<n>/`` once its last model is written, so an interrupted run
    leaves no half round (the partial folder, with its logs, is removed by
    the next run).  A round whose record (``.stamps/mix<n>.json``: the
    backend, edit script, command lines and the content of its inputs,
    the previous round's models included) is unchanged is skipped.
    The rounds run in this process, whatever the engine (gaitkit's HERest
    has no sharded E-step for mixture states).

    Returns
    -------
    list of Round
        Every round, the single-Gaussian one first; the last is final.
    """
    n_first = int(train_config["herest_iterations"])
    n_iter = mixture_iterations(train_config)
    # gaitkit's HERest accumulates mixture states in one process only (no
    # sharded E-step): the rounds run their tools here, on either backend
    backend = Backend(backend.name, tools=())
    counts = [int(n) for n in train_config["mixtures"]]
    rounds = [Round(1, os.path.relpath(first_model, folder.path), n_first,
                    _log_prob_per_frame(os.path.join(os.path.dirname(first_model),
                                                     "herest.log")) if n_first else None)]
    previous = first_model
    for n in counts[1:]:
        name = f"mix{n}"
        edit = mixture_edit(n, int(train_config["states"]))

        def tools(where, previous=previous):
            hmm = [os.path.join(where, f"hmm{i}") for i in range(n_iter + 1)]
            hhed_options = HHEdOptions(**std, macro_files=(previous,),
                                       out_file=os.path.join(hmm[0], "hmmdefs"),
                                       edit_script=os.path.join(hmm[0], "mu.hed"),
                                       hmm_list=herest_kw["hmm_list"])
            herests = [HERestOptions(**herest_kw, stats_file=os.path.join(hmm[i], "stats"),
                                     macro_files=(os.path.join(hmm[i - 1], "hmmdefs"),),
                                     out_dir=hmm[i]) for i in range(1, n_iter + 1)]
            return hmm, hhed_options, herests

        final_dir = folder.round_dir(n)
        _, hhed_options, herests = tools(final_dir)
        # the command lines as they read in the round's final folder
        key = stages.key(name, [backend.name, edit, hhed_options.to_argv()]
                         + [o.to_argv() for o in herests], inputs + [previous])
        model = folder.round_model(n, n_iter)
        if stages.done(name, key, [model]):
            report["stages"][name] = "skipped"
            for _ in range(1 + n_iter):
                tick(name)
        else:
            t0 = time.perf_counter()
            if os.path.exists(folder.stamp(name)):
                os.remove(folder.stamp(name))       # a stale record never vouches for it
            partial = folder.join(f".{name}.partial")
            _remove_tree(partial)
            hmm, hhed_options, herests = tools(partial)
            for d in hmm:
                os.makedirs(d)
            with atomic_write(hhed_options.edit_script, "w") as f:
                f.write(edit)
            steps = [(hhed_options, os.path.join(hmm[0], "hhed.log"))] + [
                (o, os.path.join(o.out_dir, "herest.log")) for o in herests]
            for (options, log), out in zip(steps, hmm):
                backend.run(options, log)
                written = os.path.join(out, "hmmdefs")
                if not os.path.isfile(written):
                    raise GaitkitError(f"{options.TOOL} did not write {written}; see {log}")
                tick(f"{name}-{os.path.basename(out)}")
            folder.install_model(os.path.join(hmm[-1], "hmmdefs"),
                                 os.path.join(partial, folder.HMMDEFS))
            old = folder.join(f".{name}.old")
            _remove_tree(old)
            if os.path.isdir(final_dir):
                os.rename(final_dir, old)
            os.rename(partial, final_dir)
            _remove_tree(old)
            seconds = time.perf_counter() - t0
            stages.mark(name, key, seconds, engine_name)
            report["stages"][name] = round(seconds, 3)
        rounds.append(Round(n, os.path.relpath(model, folder.path), n_iter,
                            _log_prob_per_frame(os.path.join(final_dir, f"hmm{n_iter}",
                                                             "herest.log"))
                            if n_iter else None))
        previous = model
    rounds[-1] = dataclasses.replace(rounds[-1], final=True)
    return rounds


def train_models(corpus_dir, model_dir, config=None, *, force=False, progress=None,
                 engine=None, ship_data=False, shard_frames=DEFAULT_SHARD_FRAMES) -> dict:
    """Train the step models of a prepared corpus (module doc for the layout).

    Parameters
    ----------
    corpus_dir : str or os.PathLike
        A folder made by ``gaitkit prepare``.
    model_dir : str or os.PathLike
        Created; earlier stages found there are reused when unchanged.
    config : dict, optional
        Recipe settings (:func:`gaitkit.recipe.config.load_config`).
    force : bool
        Rerun every stage.
    progress : callable, optional
        ``progress(stage, done, total)`` after each stage.
    engine : optional
        Where the HInit/HRest tasks (one per model) and HERest's E-step
        shards run (:func:`gaitkit.recipe.cluster.open_engine`); default in
        this process.  Every engine writes the same models.
    ship_data : bool
        Send the parameter files' bytes with HERest's shard tasks instead of
        letting the workers read them.
    shard_frames : int
        HERest's shard size (:mod:`gaitkit.train.shards`).

    Returns
    -------
    dict
        What was run: per stage its seconds (or "skipped"; a mixture round
        is one stage, ``mix<n>``), the final HERest log probability per
        frame when the log gives it, and ``rounds``: per round its
        ``mixtures`` and ``log_prob_per_frame``.
    """
    config = config or load_config()
    tc = config["train"]
    corpus_dir, model_dir = os.fspath(corpus_dir), os.fspath(model_dir)
    manifest = Manifest.of_corpus(corpus_dir)
    train = manifest.takes_of("train")
    if not train:
        raise UsageError(f"{corpus_dir}: the corpus has no training takes")
    labels = list(manifest.labels)
    engine = engine or InProcessEngine()
    backend = Backend(tc["backend"], e_step=functools.partial(
        sharded_e_step, engine=engine, shard_frames=shard_frames, ship_data=ship_data))
    folder = ModelDir(model_dir)
    folder.create()
    stages = _Stages(folder, force)
    j = folder.join
    scp = folder.train_scp
    params = [os.path.abspath(manifest.param_path(corpus_dir, f)) for f in train]
    new_scp = "".join(p + "\n" for p in params)
    old = read_text_or_none(scp)
    if old != new_scp:
        with atomic_write(scp, "w") as f:
            f.write(new_scp)
    cfg = manifest.list_path(corpus_dir, "config")
    mlf = manifest.list_path(corpus_dir, "mlf")
    models_list = folder.models_list
    write_hmm_list(models_list, labels)
    empty_hed = folder.empty_hed
    if not os.path.isfile(empty_hed):
        with atomic_write(empty_hed, "w") as f:
            f.write("")
    # every tool echoes its command line and configuration into its log (-A -D -T 1)
    std = dict(echo_command=True, show_config=True, trace=1)
    common = dict(std, configs=(cfg,))
    report = {"backend": backend.name, "engine": engine.describe(), "stages": {}}
    n_iter = int(tc["herest_iterations"])
    total = 3 + 2 * len(labels) + n_iter         # proto, HCompV, HInit+HRest each, HHEd, HERest
    total += (len(tc["mixtures"]) - 1) * (1 + mixture_iterations(tc))   # MU + HERest a round
    done = [0]

    def stage(name, options, inputs, outputs, log, before=None):
        # the backend is part of the key: models of the other backend are
        # not reused (``--backend htk`` on a gaitkit folder cross-checks)
        key = stages.key(name, [backend.name] + options.to_argv(), inputs)
        if stages.done(name, key, outputs):
            report["stages"][name] = "skipped"
        else:
            if before:
                before()
            if os.path.exists(stages.folder.stamp(name)):
                # an interrupted rerun (--force) must not leave the old record
                # vouching for a half-written output
                os.remove(stages.folder.stamp(name))
            t0 = time.perf_counter()
            backend.run(options, log)
            missing = [o for o in outputs if not os.path.exists(o)]
            if missing:
                raise GaitkitError(f"{options.TOOL} did not write {missing[0]}; see {log}")
            seconds = time.perf_counter() - t0
            stages.mark(name, key, seconds, engine.describe())
            report["stages"][name] = round(seconds, 3)
        done[0] += 1
        if progress:
            progress(name, done[0], total)

    def stage_key(name, options, inputs):
        return stages.key(name, [backend.name] + options.to_argv(), inputs)

    # proto
    proto = folder.proto
    proto_key = config_digest(manifest.vec_size, manifest.parm_kind, tc["states"],
                              tc["covariance"])
    if force or not stages.done("proto", proto_key, [proto]):
        write_proto(proto, manifest.vec_size, manifest.parm_kind, tc["states"],
                    tc["covariance"])
        stages.mark("proto", proto_key, 0.0)
    done[0] += 1
    # HCompV
    os.makedirs(j("hcompv"), exist_ok=True)
    stage("hcompv", HCompVOptions(**common, var_floor_scale=float(tc["var_floor"]),
                                  update_means=True, scripts=(scp,), out_dir=j("hcompv"),
                                  model=proto),
          params + [proto, cfg], [j("hcompv", "proto"), j("hcompv", "vFloors")],
          j("hcompv", "hcompv.log"))
    macros = j("hcompv", "macros")
    cov = "FullC" if tc["covariance"] == "full" else "DiagC"
    with open(j("hcompv", "vFloors"), encoding="utf-8") as f:
        floors = f.read()
    text = f"~o <VecSize> {manifest.vec_size} <{manifest.parm_kind}> <{cov}>\n" + floors
    if read_text_or_none(macros) != text:
        with atomic_write(macros, "w") as f:
            f.write(text)
    # HInit, HRest per model
    for d in ("hinit", "hrest"):
        os.makedirs(j(d), exist_ok=True)
    # one task per model: its HInit and HRest, skipped where unchanged
    runs, tasks = {}, []
    for m in labels:
        hinit_stage = (f"hinit-{m}",
                       HInitOptions(**common, max_iter=int(tc["hinit_iterations"]),
                                    epsilon=float(tc["epsilon"]), scripts=(scp,), mlfs=(mlf,),
                                    macro_files=(macros,), segment_label=m, output_name=m,
                                    out_dir=j("hinit"), model=proto),
                       params + [mlf, macros, proto], [j("hinit", m)], j("hinit", m + ".log"))
        hrest_stage = (f"hrest-{m}",
                       HRestOptions(**common, max_iter=int(tc["hrest_iterations"]),
                                    epsilon=float(tc["epsilon"]), scripts=(scp,), mlfs=(mlf,),
                                    macro_files=(macros,), segment_label=m, out_dir=j("hrest"),
                                    model=j("hinit", m)),
                       params + [mlf, macros, j("hinit", m)], [j("hrest", m)],
                       j("hrest", m + ".log"))
        todo = []
        for name, options, inputs, outputs, _ in (hinit_stage, hrest_stage):
            # a rerun HInit changes HRest's input: rerun HRest too
            if todo or not stages.done(name, stage_key(name, options, inputs), outputs):
                todo.append(name)
        runs[m] = [st for st in (hinit_stage, hrest_stage) if st[0] in todo]
        if runs[m]:
            tasks.append([(options, log) for _, options, _, _, log in runs[m]])
    seconds = iter(engine.map(functools.partial(_run_model_jobs, backend.name), tasks,
                              label="HInit/HRest"))
    for m in labels:
        took = next(seconds) if runs[m] else []
        ran = {st[0]: (st, t) for st, t in zip(runs[m], took)}
        for name in (f"hinit-{m}", f"hrest-{m}"):
            if name in ran:
                (_, options, inputs, outputs, log), t = ran[name]
                missing = [o for o in outputs if not os.path.exists(o)]
                if missing:
                    raise GaitkitError(f"{options.TOOL} did not write {missing[0]}; see {log}")
                stages.mark(name, stage_key(name, options, inputs), t, engine.describe())
                report["stages"][name] = round(t, 3)
            else:
                report["stages"][name] = "skipped"
            done[0] += 1
            if progress:
                progress(name, done[0], total)
    # HHEd merge
    os.makedirs(folder.hmm_dir(0), exist_ok=True)
    stage("hmm0", HHEdOptions(**std, macro_files=(macros, *(j("hrest", m) for m in labels)),
                              out_file=folder.hmm(0), edit_script=empty_hed,
                              hmm_list=models_list),
          [macros] + [j("hrest", m) for m in labels], [folder.hmm(0)],
          j("hmm0", "hhed.log"))
    # HERest iterations
    prune = tuple(float(v) for v in tc["pruning"])
    beam = beam_triple(prune, "HERest") if prune else None
    for i in range(1, n_iter + 1):
        d = folder.hmm_dir(i)
        os.makedirs(d, exist_ok=True)
        options = HERestOptions(**common, beam=beam, min_examples=int(tc["min_examples"]),
                                scripts=(scp,), mlfs=(mlf,),
                                stats_file=os.path.join(d, "stats"),
                                macro_files=(folder.hmm(i - 1),), out_dir=d,
                                hmm_list=models_list)
        stage(f"hmm{i}", options, params + [mlf, folder.hmm(i - 1)],
              [folder.hmm(i)], os.path.join(d, "herest.log"))
    # the mixture rounds: HHEd MU n + HERest, one folder per round
    def tick(name):
        done[0] += 1
        if progress:
            progress(name, done[0], total)
    rounds = _mixture_rounds(
        folder, stages, backend, tc, first_model=folder.hmm(n_iter), std=std,
        herest_kw=dict(common, beam=beam, min_examples=int(tc["min_examples"]),
                       scripts=(scp,), mlfs=(mlf,), hmm_list=models_list),
        inputs=params + [mlf, cfg], report=report, tick=tick, engine_name=engine.describe())
    final_model = folder.join(rounds[-1].model)
    folder.install_model(final_model)
    report["rounds"] = [{"mixtures": r.mixtures, "log_prob_per_frame": r.log_prob_per_frame}
                        for r in rounds]
    if rounds[-1].log_prob_per_frame is not None:
        report["log_prob_per_frame"] = rounds[-1].log_prob_per_frame
    train_stats = _train_stats(corpus_dir, train)
    tuning_path = j("tuning.json")
    tune_key = stages.key("tune", [list(SHRINKAGE_GRID), "calibration_prior"],
                          [final_model] + params)
    if stages.done("tune", tune_key, [tuning_path]):
        with open(tuning_path, encoding="utf-8") as f:
            tuning = json.load(f)
        report["tune"] = "skipped"
    else:
        tuning = _tune_stage(final_model, manifest, corpus_dir, train_stats, report)
        if tuning is not None:
            with atomic_write(tuning_path, "w") as f:
                json.dump(tuning, f, indent=1)
            stages.mark("tune", tune_key, report["tune"], engine.describe())
    if tuning is not None:
        manifest = dataclasses.replace(manifest, extra={
            **manifest.extra, "tuning": {k: tuning[k] for k in TUNING_KEYS if k in tuning}})
    manifest = dataclasses.replace(manifest, extra={
        **manifest.extra, "rounds": [r.to_dict() for r in rounds]})
    folder.write_manifest(manifest)
    folder.write_train_stats(train_stats)
    folder.write_recipe(corpus_dir, config, report, blas_threads=current_threads())
    return report
