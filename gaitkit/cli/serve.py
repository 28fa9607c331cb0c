"""``gaitkit serve`` and ``gaitkit replay``: realtime reconstruction over OSC/UDP."""
from __future__ import annotations

import json
import signal

import click

from gaitkit.errors import UsageError

__all__ = ["serve", "replay"]


def _host_port(ctx, param, value):
    if value is None:
        return None
    from gaitkit.realtime.server import parse_host_port
    try:
        return parse_host_port(value)
    except UsageError as exc:
        raise click.BadParameter(str(exc)) from None


@click.command("serve")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (0.0.0.0 for the network).")
@click.option("--port", type=click.IntRange(0, 65535), default=9000, show_default=True,
              help="UDP port to listen on (0: any free port, printed).")
@click.option("--send-to", callback=_host_port, metavar="HOST:PORT",
              help="Where output frames, status and errors go [default: back to the sender].")
@click.option("--max-streams", type=click.IntRange(1, 1024), default=8, show_default=True,
              help="Reconstructors kept at once (one per stream id or sender).")
@click.option("--eviction", type=click.Choice(["lru", "refuse"]), default="lru",
              show_default=True, help="When full: drop the least recently used stream, "
                                      "or refuse new ones.")
@click.option("--rate-limit", type=click.FloatRange(0), default=4000.0, show_default=True,
              help="Messages per second per sender (0: no limit).")
@click.option("--burst", type=click.IntRange(1), default=1000, show_default=True,
              help="Messages a sender may send at once above the rate.")
@click.option("--strategy", default="viterbi", show_default=True, help="Decoder strategy.")
@click.option("--lag", type=click.IntRange(0), default=0, show_default=True,
              help="Decoder lag (frames).")
@click.option("--past", type=click.IntRange(0), default=20, show_default=True,
              help="P: past state models in the queue.")
@click.option("--current", type=click.IntRange(1), default=1, show_default=True,
              help="C: state models pushed per iteration.")
@click.option("--future", type=click.IntRange(0), default=0, show_default=True,
              help="F: future state models (F frames of delay).")
@click.option("--mapping/--no-mapping", default=True, show_default=True,
              help="Covariance-based mapping of the state models.")
@click.option("--engine", type=click.Choice(["window", "recursive"]), default=None,
              help="MLPG engine [default: the reconstructor's, window].")
@click.option("--covariance", type=click.Choice(["diag", "full"]), default=None,
              help="MLPG precisions [default: the reconstructor's, diag].")
@click.option("--calibration", type=click.Choice(["none", "offset", "adaptive"]), default=None,
              help="Causal input calibration [default: the reconstructor's, none].")
@click.option("--input-deltas", is_flag=True, default=None,
              help="Observe the input deltas too (adds their window's delay).")
@click.option("--assignment", type=click.Choice(["hard", "soft"]), default=None,
              help="Map with the decoded state (hard) or all states by posterior (soft).")
@click.option("--shrinkage", type=click.FloatRange(0.0), default=None,
              help="Ridge shrinkage of the mapping's regressions [default: 0, exact].")
@click.option("--stdin", "use_stdin", is_flag=True,
              help="Read frames as lines of numbers on stdin, write output frames on stdout.")
@click.option("--precision", type=click.IntRange(1, 17), default=9, show_default=True,
              help="Significant digits of the values written in --stdin mode.")
def serve(model_dir, host, port, send_to, max_streams, eviction, rate_limit, burst,
          strategy, lag, past, current, future, mapping, engine, covariance, calibration,
          input_deltas, assignment, shrinkage, use_stdin, precision):
    """Reconstruct streams of input frames with the model in MODEL_DIR, live.

    Over OSC/UDP: send `/gaitkit/frame [id] x1 ... xD` (or `/gaitkit/joints
    [id] name value ...`), receive `/gaitkit/out [id] index label state
    v1 ... vK`; control with `/gaitkit/reset`, `/gaitkit/config key value`
    (past, future, lag, mapping, strategy, engine, covariance, calibration,
    input_deltas, assignment, shrinkage) and `/gaitkit/status`.  With
    --stdin: one frame per line in, one output frame per line out.
    """
    from gaitkit.realtime.server import (ServerConfig, StreamHub, UDPServer,
                                         model_dir_factory, serve_stdin)

    options = dict(strategy=strategy, lag=lag, past=past, current=current, future=future,
                   mapping=mapping)
    # the reconstructor's own defaults unless asked for
    options.update({k: v for k, v in (("engine", engine), ("covariance", covariance),
                                      ("calibration", calibration),
                                      ("input_deltas", input_deltas),
                                      ("assignment", assignment),
                                      ("shrinkage", shrinkage)) if v is not None})
    factory = model_dir_factory(model_dir, **options)
    if use_stdin:
        counts = serve_stdin(factory(), precision=precision, factory=factory)
        if counts["errors"]:
            raise click.ClickException(f"{counts['errors']} of {counts['lines']} input "
                                       "lines were refused (see above)")
        return
    hub = StreamHub(factory, ServerConfig(max_streams=max_streams, eviction=eviction,
                                          send_to=send_to, rate_limit=rate_limit,
                                          burst=burst))
    server = UDPServer(hub, host, port)
    bound = server.address
    dest = f"{send_to[0]}:{send_to[1]}" if send_to else "the sender"
    click.echo(f"gaitkit serve: listening on {bound[0]}:{bound[1]} (OSC/UDP), "
               f"{hub.input_dim} inputs -> {hub.output_dim} outputs at "
               f"{hub.frame_rate:g} fps, replies to {dest}", err=True)
    previous = signal.signal(signal.SIGTERM, lambda *_: server.stop())
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.close()
        status = hub.status()
        click.echo(f"gaitkit serve: stopped after {status['frames']} frames, "
                   f"{status['outputs']} outputs, {status['errors']} errors, "
                   f"{status['streams_created']} streams", err=True)


@click.command("replay")
@click.argument("take", type=click.Path(exists=True, dir_okay=False))
@click.option("--to", "to", required=True, callback=_host_port, metavar="HOST:PORT",
              help="The gaitkit serve to stream to.")
@click.option("--listen", default="127.0.0.1:0", show_default=True, callback=_host_port,
              metavar="[HOST:]PORT",
              help="Where replies arrive (the server's --send-to, if it has one).")
@click.option("--fast", is_flag=True, help="As fast as the server answers, not at the frame rate.")
@click.option("--window", type=click.IntRange(1), default=8, show_default=True,
              help="Frames in flight with --fast.")
@click.option("--stream-id", default=None, help="Send frames with this stream id.")
@click.option("--columns", default=None, metavar="SPEC",
              help="Parameter-file columns to send, 0-based (e.g. 0-11,24-26).")
@click.option("--manifest", type=click.Path(exists=True),
              help="Corpus manifest.json (or its folder): a BVH take's features as in "
                   "training; a corpus parameter file's input columns.")
@click.option("--timeout", type=click.FloatRange(0.01), default=2.0, show_default=True,
              help="Seconds to wait for the server's answers.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the report (latencies, lost frames) as JSON.")
@click.option("--record", "record_path", type=click.Path(dir_okay=False),
              help="Write the received output frames, one line each.")
def replay(take, to, listen, fast, window, stream_id, columns, manifest, timeout, json_path,
           record_path):
    """Stream TAKE (.bvh, or an HTK parameter file) to a server and measure it.

    Reports end-to-end latency per frame (median, 99th percentile), the
    processing latency without the reconstructor's own delay, and lost
    frames.

    Example: gaitkit replay walk.bvh --to 127.0.0.1:9000 --manifest out/corpus --fast
    """
    from gaitkit.fileio import atomic_write
    from gaitkit.realtime.replay import replay_file, write_outputs

    if stream_id is not None and stream_id.lstrip("-").isdigit():
        stream_id = int(stream_id)
    result = replay_file(take, to, listen=listen, fast=fast, window=window,
                         stream_id=stream_id, columns=columns, manifest=manifest,
                         timeout=timeout)
    report = result.to_dict()
    if json_path:
        with atomic_write(json_path, "w") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    if record_path:
        write_outputs(record_path, result)
    lat, proc = report["latency_ms"], report["processing_latency_ms"]

    def ms(x):
        return "n/a" if x is None else f"{x:.3f} ms"

    click.echo(f"{report['take']}: sent {report['frames_sent']} frames "
               f"({report['mode']}), received {report['outputs_received']}, "
               f"lost {report['lost']}, delay {report['delay_frames']} frames")
    click.echo(f"latency median {ms(lat['median'])}, p99 {ms(lat['p99'])}; "
               f"processing median {ms(proc['median'])}, p99 {ms(proc['p99'])}")
    if report["errors"]:
        click.echo("errors: " + ", ".join(f"{k} {v}" for k, v in report["errors"].items()))
