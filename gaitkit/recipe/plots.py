"""Figures of a reconstruction: trajectories, decoded states, joint errors,
stick figures.

Every function draws one PNG with matplotlib's Agg renderer (a
:class:`matplotlib.figure.Figure` on its own canvas: no pyplot, no global
backend state, safe in a server or a test run), writes it atomically and
returns its path.  matplotlib is an optional dependency, imported when a
figure is drawn (``pip install 'gaitkit[plots]'``).

Conventions: time in seconds on the horizontal axis; joint rotations are
the corpus features (rotation-vector components, radians) drawn in
degrees; positions in the skeleton's unit (BVH units).
"""
from __future__ import annotations

import os

import numpy as np

from gaitkit.corpus.columns import column_unit, rotation_joints, split_column
from gaitkit.corpus.manifest import Manifest
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.mocap import features as F
from gaitkit.mocap.skeleton import forward_kinematics
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.recipe.baselines import RidgeRegression
from gaitkit.recipe.evaluate import load_takes
from gaitkit.recipe.metrics import geodesic_angle

__all__ = ["plot_trajectories", "plot_states", "plot_joint_errors", "plot_stick_strip",
           "demo_plots", "DEMO_FILES"]

#: The files :func:`demo_plots` writes, in order.
DEMO_FILES = ("trajectories.png", "states.png", "joint_errors.png", "stick_strip.png")

_DPI = 100
_AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")      # rx ry rz, as x y z in most viewers
_LABEL_COLOURS = {"L": "#4C72B0", "R": "#DD8452"}
_OTHER_COLOURS = ("#55A868", "#8172B3", "#937860", "#DA8BC3", "#8C8C8C", "#CCB974", "#64B5CD")
_REAL, _REAL_LEFT = "0.1", "0.62"
_RECON, _RECON_LEFT = "#D62728", "#F2A09A"


def _figure(width, height):
    """A Figure on an Agg canvas, without touching pyplot's global state."""
    # matplotlib is an optional extra (gaitkit[plots]), imported when a plot is drawn
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise GaitkitError("plots need matplotlib, which is not installed: "
                           "pip install 'gaitkit[plots]'") from None
    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path):
    """Render and write atomically as a 256-colour PNG (a third of the RGBA
    size, no visible loss for line art; Pillow comes with matplotlib)."""
    from PIL import Image          # with matplotlib, an optional extra

    path = os.fspath(path)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    image = Image.fromarray(np.ascontiguousarray(rgba[..., :3]))
    image = image.quantize(256, method=Image.Quantize.FASTOCTREE)
    with atomic_write(path, "wb") as f:
        image.save(f, format="PNG", optimize=True)
    return path


def _as_2d(x, what, n_cols=None):
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise UsageError(f"{what} must have shape (T, n), got shape {a.shape}")
    if n_cols is not None and a.shape[1] != n_cols:
        raise UsageError(f"{what} has {a.shape[1]} columns, expected {n_cols}")
    if not np.all(np.isfinite(a)):
        raise UsageError(f"{what} has NaN or infinite values")
    return a


def _check_rate(frame_rate):
    try:
        rate = float(frame_rate)
    except (TypeError, ValueError):
        raise UsageError(f"frame_rate must be a number, got {frame_rate!r}") from None
    if not (np.isfinite(rate) and rate > 0):
        raise UsageError(f"frame_rate must be > 0 frames per second, got {frame_rate!r}")
    return rate


#: unit -> (panel name suffix, y label, scale from the feature's unit)
_UNITS = {"deg": ("", "rotation (deg)", 180.0 / np.pi),
          "unit": (" translation", "position (unit)", 1.0),
          "unit/s": (" velocity", "velocity (unit/s)", 1.0)}


def _unit_of(name):
    """``deg`` for a rotation column (radians in the features), ``unit/s``
    for a root velocity, ``unit`` (the skeleton's) for a position."""
    unit = column_unit(name)
    return "deg" if unit == "rad" else unit


def _groups(names):
    """Column indices per panel, in first-seen order: the rotation columns
    ``Joint.rx .ry .rz`` of a joint, or its translation or velocity columns."""
    groups = {}
    for k, n in enumerate(names):
        key = split_column(n)[0] + _UNITS[_unit_of(n)][0]
        groups.setdefault(key, []).append(k)
    return groups


def _axis_name(name):
    return split_column(name)[1] or str(name)


# -- trajectories --------------------------------------------------------------
def plot_trajectories(path, real, reconstructed, names, frame_rate, *, inputs=None,
                      input_names=None, title=None, max_inputs=6, columns=3):
    """Output trajectories, real against reconstructed, a panel per joint.

    Parameters
    ----------
    path : str or os.PathLike
        The PNG to write.
    real, reconstructed : array-like, shape (T, n_output)
        Output statics per frame, as in the corpus: rotation-vector
        components (``.rx .ry .rz``, radians) are drawn in degrees; root
        and joint translations (``.px .py .pz .height .tx .ty .tz``) in
        the skeleton's unit; root velocities (``.vfwd .vside``) in unit/s.
    names : sequence of str, length n_output
        Column names ``Joint.axis`` (``LeftLeg.rx``); the rotation columns
        of one joint share a panel (its translation or velocity columns
        another), one colour per axis, real thick and light, reconstructed
        dashed.
    frame_rate : float, frames per second
    inputs : array-like, shape (T, n_input), optional
        Input statics; the `max_inputs` rotation columns (or, without
        any, columns of the first column's unit) of largest variance are
        drawn in a panel above.
    input_names : sequence of str, length n_input, optional
    title : str, optional
    max_inputs : int
        At most this many input columns are drawn.
    columns : int
        Joint panels per row.

    Returns
    -------
    str
        `path`.
    """
    real = _as_2d(real, "real")
    rec = _as_2d(reconstructed, "reconstructed")
    if rec.shape != real.shape:
        raise UsageError(f"reconstructed has shape {rec.shape}, real {real.shape}")
    names = [str(n) for n in names]
    if len(names) != real.shape[1]:
        raise UsageError(f"{len(names)} names for {real.shape[1]} output columns")
    rate = _check_rate(frame_rate)
    n_frames = real.shape[0]
    if n_frames < 2:
        raise UsageError(f"trajectories need at least 2 frames, got {n_frames}")
    if inputs is not None:
        inputs = _as_2d(inputs, "inputs")
        if inputs.shape[0] != n_frames:
            raise UsageError(f"inputs have {inputs.shape[0]} frames, outputs {n_frames}")
        if input_names is None:
            input_names = [f"input {k}" for k in range(inputs.shape[1])]
        input_names = [str(n) for n in input_names]
        if len(input_names) != inputs.shape[1]:
            raise UsageError(f"{len(input_names)} input names for {inputs.shape[1]} "
                             f"input columns")
    if not (isinstance(columns, (int, np.integer)) and columns >= 1):
        raise UsageError(f"columns must be a whole number >= 1, got {columns!r}")

    groups = _groups(names)
    n_cols = min(int(columns), len(groups))
    n_rows = -(-len(groups) // n_cols)
    has_in = inputs is not None
    width, height = 4.0 * n_cols, 2.3 * (n_rows + (1.1 if has_in else 0)) + 1.1
    fig = _figure(width, height)
    # fixed margins in inches (tight_layout costs more than the drawing):
    # tick labels and y label on the left, the figure legend at the bottom,
    # the title on top, each panel's title and x label between the rows
    cell_h = (height - 1.1) / (n_rows + (1.1 if has_in else 0))
    grid = fig.add_gridspec(n_rows + has_in, n_cols,
                            height_ratios=([1.1] if has_in else []) + [1] * n_rows,
                            left=0.75 / width, right=1 - 0.15 / width,
                            bottom=(0.62 + 0.45) / height, top=1 - 0.8 / height,
                            hspace=0.8 / (cell_h - 0.8), wspace=0.7 / (4.0 - 0.7))
    t = np.arange(n_frames) / rate
    shared = None
    from matplotlib.lines import Line2D          # optional extra, as in _figure
    for g, (key, cols) in enumerate(groups.items()):
        r, c = divmod(g, n_cols)
        ax = fig.add_subplot(grid[r + has_in, c], sharex=shared)
        shared = shared or ax
        unit = _unit_of(names[cols[0]])
        _, ylabel, scale = _UNITS[unit]
        for k, col in enumerate(cols):
            colour = _AXIS_COLOURS[k % 3] if len(cols) <= 3 else None
            line, = ax.plot(t, scale * real[:, col], color=colour, lw=2.6, alpha=0.4,
                            solid_capstyle="butt", label=_axis_name(names[col]))
            ax.plot(t, scale * rec[:, col], color=line.get_color(), lw=1.3, dashes=(4, 1.5))
        err = scale * np.sqrt(np.mean((real[:, cols] - rec[:, cols]) ** 2))
        ax.set_title(f"{key}  (RMS error " + (f"{err:.1f}°)" if unit == "deg"
                                               else f"{err:.3g} {unit})"),
                     fontsize=11.5)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.tick_params(labelsize=9.5)
        if c == 0 or unit != "deg":
            ax.set_ylabel(ylabel, fontsize=10.5)
        if unit != "deg" or len(cols) > 3:
            ax.legend(fontsize=8.5, loc="upper right", frameon=False, ncol=len(cols))
        if r == n_rows - 1 or g + n_cols >= len(groups):
            ax.set_xlabel("time (s)", fontsize=10.5)
    ax.set_xlim(t[0], t[-1])
    # one legend for the figure: rotation axis colours and line styles
    handles, labels, legend_title = [], [], None
    rot_groups = [c for c in groups.values() if _unit_of(names[c[0]]) == "deg" and len(c) <= 3]
    if rot_groups:
        first = max(rot_groups, key=len)
        handles = [Line2D([], [], color=_AXIS_COLOURS[k], lw=1.6) for k in range(len(first))]
        labels = [_axis_name(names[col]) for col in first]
        legend_title = "rotation-vector components of each joint's local rotation, in degrees"
    handles += [Line2D([], [], color="0.3", lw=2.6, alpha=0.4),
                Line2D([], [], color="0.3", lw=1.3, dashes=(4, 1.5))]
    labels += ["real", "reconstructed"]
    if has_in:
        ax_in = fig.add_subplot(grid[0, :], sharex=shared)
        # one unit in the panel: the rotations if there are any
        units = [_unit_of(n) for n in input_names]
        unit = "deg" if "deg" in units else units[0]
        usable = np.array([u == unit for u in units])
        _, ylabel, scale = _UNITS[unit]
        sd = np.where(usable, inputs.std(axis=0), -1.0)
        pick = np.sort(np.argsort(-sd, kind="stable")[:min(max(1, int(max_inputs)),
                                                           int(usable.sum()))])
        for k in pick:
            ax_in.plot(t, scale * inputs[:, k], lw=1.2, label=input_names[k])
        more = int(usable.sum()) - pick.size
        ax_in.set_title("inputs (observed)" + (f": the {pick.size} of {int(usable.sum())} "
                                                f"columns with the largest variance"
                                                if more else ""), fontsize=11.5)
        ax_in.set_ylabel(ylabel, fontsize=10.5)
        ax_in.set_xlabel("time (s)", fontsize=10.5)
        ax_in.grid(True, lw=0.4, alpha=0.5)
        ax_in.tick_params(labelsize=9.5)
        lo, hi = ax_in.get_ylim()
        ax_in.set_ylim(lo, hi + 0.4 * (hi - lo))        # room for the legend row
        ax_in.legend(fontsize=9.5, loc="upper center", ncol=min(pick.size, 6), frameon=False,
                     handlelength=1.5, columnspacing=1.2)
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.005),
               ncol=len(labels), fontsize=10.5, frameon=False, title=legend_title,
               title_fontsize=10.5)
    fig.suptitle(title or ("output joint rotations" if len(rot_groups) == len(groups)
                          else "outputs") + ": real vs reconstructed", fontsize=13,
                 y=1 - 0.1 / height, va="top")
    return _save(fig, path)


# -- decoded states -------------------------------------------------------------
def _label_colours(names):
    colours, k = {}, 0
    for n in names:
        if n in colours:
            continue
        if n in _LABEL_COLOURS:
            colours[n] = _LABEL_COLOURS[n]
        elif n == "":
            colours[n] = "0.85"
        else:
            colours[n] = _OTHER_COLOURS[k % len(_OTHER_COLOURS)]
            k += 1
    return colours


def _runs(labels, states=None):
    """(start, end, name) runs of equal consecutive labels; with `states`, a
    state number going down also starts a run (a step after a step of the
    same name)."""
    out, start = [], 0
    for t in range(1, len(labels) + 1):
        if t == len(labels) or labels[t] != labels[start] or \
                (states is not None and states[t] < states[t - 1]):
            out.append((start, t, labels[start]))
            start = t
    return out


def _check_reference(reference):
    out = []
    for k, item in enumerate(reference):
        try:
            start, end, name = item
            start, end = int(start), int(end)
        except (TypeError, ValueError):
            raise UsageError(f"reference entry {k} must be (start_frame, end_frame, name), "
                             f"got {item!r}") from None
        if not 0 <= start < end:
            raise UsageError(f"reference entry {k}: frames {start}..{end} must satisfy "
                             f"0 <= start < end")
        out.append((start, end, str(name)))
    return out


def plot_states(path, labels, states, frame_rate, *, reference=None, title=None):
    """The decoded step and state of every frame over time.

    Parameters
    ----------
    path : str or os.PathLike
    labels : sequence of str, length T
        Decoded model (step, ``L``/``R``) per frame.
    states : array-like of int, shape (T,)
        Decoded HTK state number per frame (2 .. N-1).
    frame_rate : float, frames per second
    reference : sequence of (int, int, str), optional
        Reference steps as (start_frame, end_frame, name), end exclusive
        (a corpus manifest's ``steps``); drawn as a band above the
        decoded one, with the step agreement in the title (the share of
        frames whose decoded step is the reference's; not decode's state
        agreement, which compares (model, state) with the offline
        alignment).
    title : str, optional

    Returns
    -------
    str
        `path`.
    """
    labels = [str(x) for x in labels]
    states = np.asarray(states)
    if states.ndim != 1:
        raise UsageError(f"states must have shape (T,), got shape {states.shape}")
    if states.size and not np.issubdtype(states.dtype, np.integer):
        if not np.all(np.isfinite(states)) or np.any(states != np.round(states)):
            raise UsageError("states must be whole HTK state numbers")
        states = states.astype(np.intp)
    if len(labels) != states.size:
        raise UsageError(f"{len(labels)} labels for {states.size} states")
    n_frames = states.size
    if n_frames == 0:
        raise UsageError("no frames to plot")
    rate = _check_rate(frame_rate)
    ref = _check_reference(reference) if reference is not None else None

    names = labels + ([r[2] for r in ref] if ref else [])
    colours = _label_colours(sorted(set(names), key=lambda n: (n not in _LABEL_COLOURS, n)))
    fig = _figure(11, 3.6 if ref else 3.2)
    grid = fig.add_gridspec(2, 1, height_ratios=(0.9 if ref else 0.5, 2.2), hspace=0.08)
    ax_band = fig.add_subplot(grid[0])
    ax = fig.add_subplot(grid[1], sharex=ax_band)
    rows = [("decoded", _runs(labels, states))]
    if ref:
        rows.insert(0, ("reference", ref))
    for y, (_, runs) in enumerate(reversed(rows)):
        for start, end, name in runs:
            ax_band.broken_barh([(start / rate, (end - start) / rate)], (y + 0.1, 0.8),
                                facecolors=colours[name], edgecolors="white", linewidth=0.8)
            if (end - start) / rate > 0.012 * n_frames / rate and name:
                ax_band.text((start + end) / 2 / rate, y + 0.5, name, ha="center",
                             va="center", fontsize=9.5, color="white", fontweight="bold")
    ax_band.set_yticks([y + 0.5 for y in range(len(rows))])
    ax_band.set_yticklabels([r[0] for r in reversed(rows)], fontsize=10.5)
    ax_band.set_ylim(0, len(rows))
    ax_band.tick_params(axis="x", labelbottom=False, length=0)
    for s in ("top", "right", "left"):
        ax_band.spines[s].set_visible(False)
    # state number as a step line over label-coloured background
    t = np.arange(n_frames + 1) / rate
    for start, end, name in _runs(labels, states):
        ax.axvspan(start / rate, end / rate, color=colours[name], alpha=0.18, lw=0)
    ax.stairs(states, t, color="0.1", lw=1.4, baseline=None)
    lo, hi = int(states.min()), int(states.max())
    ax.set_yticks(range(lo, hi + 1))
    ax.set_ylim(lo - 0.5, hi + 0.5)
    ax.set_ylabel("HTK state", fontsize=10.5)
    ax.set_xlabel("time (s)", fontsize=10.5)
    ax.set_xlim(0, n_frames / rate)
    ax.grid(True, axis="x", lw=0.4, alpha=0.5)
    ax.tick_params(labelsize=9.5)
    from matplotlib.patches import Patch          # optional extra, as in _figure
    used = [n for n in colours if n]
    fig.legend([Patch(color=colours[n]) for n in used], [f"step {n}" for n in used],
               loc="lower right", bbox_to_anchor=(0.99, 0.0), ncol=len(used), fontsize=9.5,
               frameon=False)
    head = title or "decoded steps and states"
    if ref:
        ref_frames = np.full(n_frames, None, dtype=object)
        for start, end, name in ref:
            ref_frames[start:min(end, n_frames)] = name
        known = np.array([r is not None for r in ref_frames])
        if known.any():
            agree = np.mean([labels[k] == ref_frames[k] for k in np.flatnonzero(known)])
            head += f"  (step agreement with the reference {100 * agree:.1f} %)"
    ax_band.set_title(head, fontsize=12, loc="left")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.86, bottom=0.15)
    return _save(fig, path)


# -- joint errors ----------------------------------------------------------------
def plot_joint_errors(path, joints, errors, *, unit="deg", conditions=None, title=None):
    """Per-joint error bars (mean ± standard deviation), conditions side by side.

    Parameters
    ----------
    path : str or os.PathLike
    joints : sequence of str, length J
    errors : array-like, shape (N, J), or sequence of C such arrays
        Error per frame (or per take) and joint, e.g. geodesic angles in
        degrees (:func:`gaitkit.recipe.metrics.geodesic_angle`); one array
        per condition when `conditions` is given (their N may differ).
    unit : str
        The errors' unit, for the axis label.
    conditions : sequence of str, length C, optional
        Condition names (e.g. ``["mapping", "no mapping", "ridge"]``).
    title : str, optional

    Returns
    -------
    str
        `path`.
    """
    joints = [str(j) for j in joints]
    if not joints:
        raise UsageError("no joints to plot")
    if conditions is None:
        sets, conditions = [errors], [""]
    else:
        conditions = [str(c) for c in conditions]
        if isinstance(errors, np.ndarray) and errors.ndim == 2:
            raise UsageError(f"{len(conditions)} conditions need one error array each, "
                             f"got a single array of shape {errors.shape}")
        sets = list(errors)
        if len(sets) != len(conditions):
            raise UsageError(f"{len(sets)} error arrays for {len(conditions)} conditions")
        if not conditions:
            raise UsageError("no conditions to plot")
    arrays = []
    for name, e in zip(conditions, sets):
        what = f"errors of {name!r}" if name else "errors"
        a = np.asarray(e, dtype=np.float64)
        if a.ndim == 1 and len(joints) == a.size:
            a = a[None, :]
        a = _as_2d(a, what, len(joints))
        if a.shape[0] == 0:
            raise UsageError(f"{what} has no rows")
        arrays.append(a)
    n_cond, n_joints = len(arrays), len(joints)
    fig = _figure(max(6.0, 0.55 * n_joints * max(1.0, n_cond / 2) + 2.0),
                  4.0 + 0.22 * n_cond)
    ax = fig.add_subplot()
    width = 0.8 / n_cond
    x = np.arange(n_joints)
    palette = ("#4C72B0", "#C44E52", "#8C8C8C", "#55A868", "#8172B3", "#CCB974", "#64B5CD")
    for k, (name, a) in enumerate(zip(conditions, arrays)):
        mean, sd = a.mean(axis=0), a.std(axis=0)
        label = f"{name}: mean {a.mean():.2f} {unit}" if name else f"mean {a.mean():.2f} {unit}"
        ax.bar(x + (k - (n_cond - 1) / 2) * width, mean, width * 0.92, yerr=sd,
               color=palette[k % len(palette)], ecolor="0.25", capsize=2.5,
               error_kw={"lw": 0.9}, label=label)
    ax.set_xticks(x)
    ax.set_xticklabels(joints, rotation=30 if n_joints > 5 else 0, ha="right" if n_joints > 5
                       else "center", fontsize=10.5)
    ax.set_ylabel(f"error ({unit}), mean ± std", fontsize=11)
    ax.set_xlim(-0.6, n_joints - 0.4)
    top = max(float((a.mean(axis=0) + a.std(axis=0)).max()) for a in arrays)
    ax.set_ylim(0, (top if top > 0 else 1.0) * 1.05)
    ax.grid(True, axis="y", lw=0.4, alpha=0.6)
    ax.set_axisbelow(True)
    ax.tick_params(axis="y", labelsize=10)
    if n_cond > 1 or conditions[0]:
        # as many columns above the axes as fit (about 7 px a character at 10.5 pt)
        chars = max(len(h) for h in ax.get_legend_handles_labels()[1]) + 5
        ncol = max(1, min(n_cond, int(0.85 * fig.get_figwidth() * _DPI / (7 * chars))))
        ax.legend(fontsize=10.5, loc="lower left", bbox_to_anchor=(0.0, 1.0),
                  ncol=ncol, frameon=False, handlelength=1.2, columnspacing=1.2)
    else:
        ax.legend(fontsize=10.5, loc="upper right", frameon=False)
    fig.suptitle(title or "per-joint error", fontsize=12)
    fig.tight_layout()
    return _save(fig, path)


# -- stick figures ---------------------------------------------------------------
def _check_parents(parents, n_joints):
    p = np.asarray(parents)
    if p.ndim != 1 or p.size != n_joints:
        raise UsageError(f"parents must have one entry per joint ({n_joints}), "
                         f"got shape {p.shape}")
    if p.size and not np.issubdtype(p.dtype, np.integer):
        raise UsageError("parents must be joint indices (integers)")
    p = p.astype(np.intp)
    bad = [j for j in range(n_joints) if not -1 <= p[j] < j]
    if bad:
        raise UsageError(f"joint {bad[0]}: parent index {p[bad[0]]} must be -1 or an "
                         f"earlier joint")
    return p


def _sides(names, n_joints):
    """0 for a left-side joint, 1 for the others (right and centre)."""
    side = np.ones(n_joints, dtype=np.intp)
    if names is None:
        return side
    names = [str(n) for n in names]
    if len(names) != n_joints:
        raise UsageError(f"{len(names)} joint names for {n_joints} joints")
    for j, n in enumerate(names):
        low = n.lower()
        if low.startswith("left") or low.startswith(("l_", "l.")) or \
                low.endswith(("_l", ".l")):
            side[j] = 0
    return side


def _forward_axis(real, parents, up_axis):
    """Unit horizontal direction of the walk (module doc of plot_stick_strip)."""
    horiz = [a for a in range(3) if a != up_axis]
    h = real[..., horiz]                                     # (T, J, 2)
    centred = (h - h.mean(axis=0)).reshape(-1, 2)
    cov = centred.T @ centred
    w, v = np.linalg.eigh(cov)
    d = v[:, np.argmax(w)]
    roots = np.flatnonzero(parents < 0)
    travel = h[-1, roots].mean(axis=0) - h[0, roots].mean(axis=0)
    extent = np.ptp(real[..., up_axis]) or 1.0
    if abs(travel @ d) > 0.05 * extent:
        sign = np.sign(travel @ d)
    else:
        # walking in place: the leaf bones (toes, the head's end) that stick
        # out horizontally point forward
        children = np.zeros(parents.size, dtype=bool)
        children[parents[parents >= 0]] = True
        leaves = [j for j in range(parents.size) if not children[j] and parents[j] >= 0]
        bones = h[:, leaves] - h[:, parents[leaves]] if leaves else np.zeros((1, 1, 2))
        s = float(np.sum(bones @ d))
        sign = 1.0 if s >= 0 else -1.0
    full = np.zeros(3)
    full[horiz] = d * sign
    return full


def plot_stick_strip(path, parents, real_positions, recon_positions, frames, *, up_axis=1,
                     title=None, frame_rate=None, forward=None, rows="overlay", names=None,
                     centre=None):
    """A strip of side-view stick figures, real and reconstructed.

    The figures are projected on the vertical plane of the walk: the up
    axis and the horizontal direction in which the real joints move most
    (the first principal axis of their horizontal positions; its sign
    makes the body's travel, or when walking in place the horizontal
    leaf bones such as the toes, point right).  Each figure is centred on
    its `centre` joint and the figures are laid side by side, equal aspect.

    Parameters
    ----------
    path : str or os.PathLike
    parents : array-like of int, shape (J,)
        Parent index of each joint, -1 for a root (``Skeleton.parents``).
    real_positions, recon_positions : array-like, shape (T, J, 3)
        World joint positions (forward kinematics), in the skeleton's unit.
    frames : sequence of int
        The frames to draw, left to right.
    up_axis : {0, 1, 2}
        The vertical axis (BVH: 1, +Y up).
    title : str, optional
    frame_rate : float, optional
        Frames per second: label each figure with its time instead of its
        frame number.
    forward : array-like, shape (3,), optional
        The walk's direction, overriding the automatic one.
    rows : {"overlay", "two"}
        Reconstructed drawn over the real figure (coloured over dark
        grey), or real and reconstructed in two rows.
    names : sequence of str, length J, optional
        Joint names: bones of the left side (``Left...``, ``L_...``,
        ``..._L``) are drawn in a lighter shade, so the legs can be told
        apart.
    centre : int, optional
        The joint each figure is centred on (default the first root); only
        it and the joints below it are drawn, so a static ground-level
        root above the hips (Bandai-Namco's ``joint_Root``) adds no bone
        from the world origin.

    Returns
    -------
    str
        `path`.
    """
    real = np.asarray(real_positions, dtype=np.float64)
    rec = np.asarray(recon_positions, dtype=np.float64)
    if real.ndim != 3 or real.shape[-1] != 3:
        raise UsageError(f"real_positions must have shape (T, J, 3), got shape {real.shape}")
    if rec.shape != real.shape:
        raise UsageError(f"recon_positions has shape {rec.shape}, real_positions "
                         f"{real.shape}")
    if not (np.all(np.isfinite(real)) and np.all(np.isfinite(rec))):
        raise UsageError("positions have NaN or infinite values")
    n_frames, n_joints = real.shape[:2]
    p = _check_parents(parents, n_joints)
    if up_axis not in (0, 1, 2):
        raise UsageError(f"up_axis must be 0, 1 or 2, got {up_axis!r}")
    if rows not in ("overlay", "two"):
        raise UsageError(f"rows must be 'overlay' or 'two', got {rows!r}")
    frames = [int(f) for f in np.asarray(frames).reshape(-1)]
    if not frames:
        raise UsageError("no frames to draw")
    bad = [f for f in frames if not 0 <= f < n_frames]
    if bad:
        raise UsageError(f"frame {bad[0]} is outside the take's {n_frames} frames")
    rate = _check_rate(frame_rate) if frame_rate is not None else None
    side = _sides(names, n_joints)
    if centre is None:
        centre = int(np.flatnonzero(p < 0)[0])
    elif not (isinstance(centre, (int, np.integer)) and 0 <= centre < n_joints):
        raise UsageError(f"centre must be a joint index 0..{n_joints - 1}, got {centre!r}")
    # the centre joint's subtree, re-indexed (the centre comes first in it)
    keep = np.zeros(n_joints, dtype=bool)
    for j in range(n_joints):
        keep[j] = j == centre or (p[j] >= 0 and keep[p[j]])
    index = np.cumsum(keep) - 1
    p = np.where(np.arange(n_joints) == centre, -1, index[np.maximum(p, 0)])[keep]
    real, rec, side = real[:, keep], rec[:, keep], side[keep]
    n_joints = int(keep.sum())
    if forward is None:
        fwd = _forward_axis(real, p, up_axis)
    else:
        fwd = np.asarray(forward, dtype=np.float64).reshape(-1)
        if fwd.shape != (3,):
            raise UsageError(f"forward must have 3 components, got shape {fwd.shape}")
        fwd[up_axis] = 0.0
        if not np.linalg.norm(fwd) > 0:
            raise UsageError("forward must have a horizontal component")
        fwd = fwd / np.linalg.norm(fwd)

    root = 0
    sel = np.asarray(frames)

    def project(pos):
        x = pos[sel] @ fwd
        return x - x[:, root:root + 1], pos[sel][..., up_axis]

    xr, yr = project(real)
    xc, yc = project(rec)
    xs = np.concatenate([xr, xc], axis=1)
    left, right = max(-xs.min(), 0.0), max(xs.max(), 0.0)
    height = max(np.ptp(np.concatenate([yr, yc])), 1e-9)
    spacing = max(1.12 * (left + right), 0.3 * height)
    ground = min(yr.min(), yc.min())
    n = len(frames)
    two = rows == "two"
    strip_w = n * spacing
    fig_w = min(14.0, max(6.0, 1.1 * n + 1.0))
    row_h = fig_w * height / strip_w * 1.08
    fig = _figure(fig_w, (2 if two else 1) * row_h + 0.9 + 0.35)
    axes = [fig.add_subplot(2, 1, k + 1) for k in range(2)] if two else [fig.add_subplot()]
    # matplotlib is an optional extra, as in _figure
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    bones = [(j, int(p[j])) for j in range(n_joints) if p[j] >= 0]
    # (name, x, y, colour of the left / right / other bones, line width)
    real_style = ("real", xr, yr, (_REAL_LEFT, _REAL, _REAL), 2.6)
    rec_style = ("reconstructed", xc, yc, (_RECON_LEFT, _RECON, _RECON), 1.5)
    layers = [[real_style], [rec_style]] if two else [[real_style, rec_style]]
    for ax, layer in zip(axes, layers):
        for k in range(n):
            off = k * spacing + (spacing - left - right) / 2 + left
            for _, x, y, colours, lw in layer:
                # the left side first, so the right side (nearer a viewer on
                # the walker's right) is drawn over it
                order = sorted(bones, key=lambda b: side[b[0]] != 0)
                segs = [[(x[k, j] + off, y[k, j]), (x[k, q] + off, y[k, q])] for j, q in order]
                cols = [colours[side[j]] for j, _ in order]
                ax.add_collection(LineCollection(segs, colors=cols, linewidths=lw,
                                                 capstyle="round", joinstyle="round"))
            lab = f"{frames[k] / rate:.2f} s" if rate else f"frame {frames[k]}"
            ax.text(off, ground - 0.06 * height, lab, ha="center", va="top", fontsize=10,
                    color="0.3")
        ax.axhline(ground, color="0.6", lw=0.8)
        ax.set_xlim(0, strip_w)
        ax.set_ylim(ground - 0.16 * height, ground + 1.04 * height)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for s in ax.spines.values():
            s.set_visible(False)
        if two:
            ax.set_title(layer[0][0], fontsize=10.5, loc="left", color=layer[0][3][1])
    handles = [Line2D([], [], color=_REAL, lw=2.6), Line2D([], [], color=_RECON, lw=1.6)]
    labels = ["real", "reconstructed"]
    if np.any(side == 0):
        handles[1:1] = [Line2D([], [], color=_REAL_LEFT, lw=2.6)]
        labels = ["real", "real, left side", "reconstructed"]
        handles.append(Line2D([], [], color=_RECON_LEFT, lw=1.6))
        labels.append("reconstructed, left side")
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=10.5,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(title or "side view, walking to the right", fontsize=12, x=0.01, ha="left")
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.4 / fig.get_figheight(),
                        top=1 - 0.55 / fig.get_figheight())
    return _save(fig, path)


# -- the demo ------------------------------------------------------------------
def _cycle_frames(steps, n_frames, n_figures=9, skip_steps=2):
    """`n_figures` frames evenly over one gait cycle (two steps) of a take."""
    steps = [(int(s), int(e)) for s, e, _ in steps or ()]
    if len(steps) >= skip_steps + 2:
        start, end = steps[skip_steps][0], steps[skip_steps + 1][1]
    else:
        start, end = n_frames // 4, min(n_frames, n_frames // 4 + 32)
    end = max(min(end, n_frames), start + 1)
    return np.unique(np.linspace(start, end - 1, n_figures).round().astype(int))


def crop_note(take) -> str:
    """Why a prepared take has fewer frames than its BVH, for a plot title.

    `take` is a corpus manifest's entry (a dict, or an object with the same
    attributes): ``prepare`` keeps the frames from the first to the last
    step boundary and crops the partial steps at the ends.  Empty when
    nothing was cropped or the entry does not say.
    """
    def get(key):
        return take.get(key) if isinstance(take, dict) else getattr(take, key, None)
    start, end, total = get("crop_start"), get("crop_end"), get("bvh_frames")
    if None in (start, end, total) or (start == 0 and end == total):
        return ""
    return f"frames {start}-{end} of {total}: prepare keeps whole steps only"


def demo_plots(out_dir, corpus_dir, model_dir, *, take=None, options=None) -> list:
    """The four figures of one test take: trajectories, states, joint errors,
    stick figures.

    The take is reconstructed by the reconstructor of `model_dir` with
    `options`, and (unless `options` already turn it off) again with
    ``mapping=False`` (every frame its state's mean); a ridge regression
    from the current input frame, fitted on the corpus' training takes, is
    the frame-wise baseline of the error bars.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Where ``trajectories.png``, ``states.png``, ``joint_errors.png``
        and ``stick_strip.png`` are written (created if needed).
    corpus_dir : str or os.PathLike
        The prepared corpus the models were trained on.
    model_dir : str or os.PathLike
        A ``gaitkit train`` folder.
    take : str, optional
        Name of a test take (default the first).
    options : dict, optional
        :class:`~gaitkit.realtime.reconstructor.Reconstructor` options.

    Returns
    -------
    list of str
        The four paths, in :data:`DEMO_FILES` order.
    """
    _figure(1, 1)            # fail early, before any work, without matplotlib
    options = dict(options or {})
    rec = Reconstructor.from_model_dir(model_dir, **options)
    manifest = Manifest.of_corpus(corpus_dir)
    rec.manifest.check_compatible(manifest, model=os.fspath(model_dir),
                                  corpus=os.fspath(corpus_dir))
    tests = load_takes(os.fspath(corpus_dir), manifest, "test")
    if not tests:
        raise UsageError(f"{os.fspath(corpus_dir)}: the corpus has no test takes to plot")
    if take is None:
        name, style, statics = tests[0]
    else:
        found = [t for t in tests if t[0] == take]
        if not found:
            raise UsageError(f"no test take {take!r} in {os.fspath(corpus_dir)} (test takes: "
                             f"{', '.join(t[0] for t in tests)})")
        name, style, statics = found[0]
    entry = manifest.take(name)
    in_static, out_static = rec.in_static, rec.out_static
    x = statics[:, in_static]
    y_real = statics[:, out_static]
    result = rec.replay(x)
    mode = "mapping" if rec.options["mapping"] else "no mapping (state means)"
    conds, preds = [mode], [result.outputs]
    if rec.options["mapping"]:
        plain = Reconstructor.from_model_dir(model_dir, **dict(options, mapping=False))
        conds.append("no mapping (state means)")
        preds.append(plain.replay(x).outputs)
    train = load_takes(os.fspath(corpus_dir), manifest, "train")
    ridge = None
    if train:
        ridge = RidgeRegression().fit([s[:, in_static] for _, _, s in train],
                                      [s[:, out_static] for _, _, s in train])
    rate = rec.frame_rate

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f) for f in DEMO_FILES]
    names = rec.output_names
    note = crop_note(entry)
    note = f"\n{note}" if note else ""
    plot_trajectories(paths[0], y_real, result.outputs, names, rate, inputs=x,
                      input_names=rec.input_names,
                      title=f"{name}: real vs reconstructed outputs ({mode}, "
                            f"P{rec.options['past']} F{rec.options['future']}){note}")
    plot_states(paths[1], result.labels, result.states, rate, reference=list(entry.steps),
                title=f"{name}: decoded steps and states{note}")
    rot = rotation_joints(names)
    joints = [j for j, _ in rot]
    cols = np.array([c for _, c in rot], dtype=np.intp).reshape(-1, 3)
    errs = []
    if ridge is not None:
        conds.append("ridge (frame-wise)")
        preds.append(ridge.predict(x))
    for y in preds:
        errs.append(geodesic_angle(y_real[:, cols], y[:, cols]))
    plot_joint_errors(paths[2], joints, errs, unit="deg", conditions=conds,
                      title=f"{name}: geodesic rotation error per joint over "
                            f"{statics.shape[0]} frames{note}")
    spec = manifest.features
    frame_time = manifest.frame_time
    origin = entry.origin
    full = statics.copy()
    full[:, out_static] = result.outputs
    pos_real = forward_kinematics(spec.skeleton, F.features_to_pose(
        statics, spec, frame_time=frame_time, origin=origin))[0]
    pos_rec = forward_kinematics(spec.skeleton, F.features_to_pose(
        full, spec, frame_time=frame_time, origin=origin))[0]
    frames = _cycle_frames(list(entry.steps), statics.shape[0])
    plot_stick_strip(paths[3], spec.skeleton.parents, pos_real, pos_rec, frames,
                     names=spec.skeleton.names, centre=spec.skeleton.index(spec.root_joint),
                     frame_rate=rate,
                     title=f"{name}: one gait cycle, side view (walking to the right)")
    return paths
