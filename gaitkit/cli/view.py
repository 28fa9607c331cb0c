"""``gaitkit view``: takes as animated stick figures (HTML, GIF or MP4)."""
from __future__ import annotations

import click

from gaitkit.recipe.view import DEFAULT_MAX_FRAMES, parse_frame_range, view_files

__all__ = ["view"]


@click.command("view")
@click.argument("bvh_files", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", "out_path", required=True, type=click.Path(dir_okay=False),
              help="OUT.html (a self-contained page), OUT.gif or OUT.mp4 (needs ffmpeg).")
@click.option("--overlay", is_flag=True,
              help="Draw every take in one panel instead of side by side.")
@click.option("--azimuth", type=click.FloatRange(-360.0, 360.0), default=0.0,
              show_default=True,
              help="Camera angle round the vertical, degrees: 0 from the walker's right "
                   "(walking to the right), 90 from the front, -90 from behind.")
@click.option("--elevation", type=click.FloatRange(-89.0, 89.0), default=10.0,
              show_default=True, help="Camera height above the horizon, degrees.")
@click.option("--frames", "frame_range", default=None, metavar="START:END",
              help="Frames to show (END exclusive; either may be left out), in the first "
                   "take's frame numbers.")
@click.option("--fps", type=click.FloatRange(0.1, 1000.0), default=None,
              show_default="the first take's frame rate", help="Playback frames per second.")
@click.option("--highlight", type=click.FloatRange(0.0, 180.0), default=20.0,
              show_default=True, metavar="DEG",
              help="Colour the joints whose local rotation differs from the first take's "
                   "by more than DEG degrees (0: off).")
@click.option("--labels", "label_files", multiple=True,
              type=click.Path(exists=True, dir_okay=False),
              help="Step labels to show under the figures: an MLF (each take gets the entry "
                   "of its file name) or a label file named as a take (e.g. the output of "
                   "reconstruct --labels). Repeatable.")
@click.option("--name", "names", multiple=True, show_default="the file names",
              help="Caption of each take, in order. Repeatable.")
@click.option("--max-frames", type=click.IntRange(1, 10_000_000), default=None,
              show_default=f"{DEFAULT_MAX_FRAMES['html']} for HTML and MP4, "
                           f"{DEFAULT_MAX_FRAMES['gif']} for GIF",
              help="Refuse to show more frames than this (memory; the GIF writer holds "
                   "every frame).")
def view(bvh_files, out_path, overlay, azimuth, elevation, frame_range, fps, highlight,
         label_files, names, max_frames):
    """Draw BVH takes as moving stick figures, one camera for all.

    The first take is the reference: its frame rate is the clock (other
    takes are resampled to it) and the highlights compare with it.  Each
    take uses its own skeleton's forward kinematics, so the input and the
    output of gaitkit reconstruct can be compared directly.

    Example: gaitkit view walk.bvh walk_full.bvh -o walk.html --labels walk_full.lab
    """
    scene = view_files(list(bvh_files), out_path, labels=list(label_files),
                       names=list(names) or None, overlay=overlay, azimuth=azimuth,
                       elevation=elevation, frames=parse_frame_range(frame_range), fps=fps,
                       highlight=highlight or None, max_frames=max_frames)
    root = click.get_current_context().find_root()
    if not (root.obj and root.obj.get("quiet")):
        click.echo(f"gaitkit view: {len(scene.takes)} take(s), {scene.n_frames} frames "
                   f"from frame {scene.start} -> {out_path}")
