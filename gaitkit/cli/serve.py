"""``gaitkit serve`` and ``gaitkit replay``: realtime reconstruction over OSC/UDP."""
from __future__ import annotations

import dataclasses
import json
import signal

import click

from gaitkit.cli.options import cli_values, click_options
from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.realtime import server as serving
from gaitkit.realtime.options import ReconstructorOptions
from gaitkit.realtime.protocol import ServerConfig
from gaitkit.realtime.replay import replay_file, write_outputs
from gaitkit.realtime.udp import parse_host_port

__all__ = ["serve", "replay"]


def _host_port(ctx, param, value):
    if value is None:
        return None
    try:
        return parse_host_port(value)
    except UsageError as exc:
        raise click.BadParameter(str(exc)) from None


def _limits(f):
    """The server's limits as options (ServerConfig's fields and defaults)."""
    d = ServerConfig()
    for opt in reversed([
        click.option("--max-streams", type=click.IntRange(1, 1024), default=d.max_streams,
                     show_default=True, help="Reconstructors kept at once (one per stream id "
                     "or sender); lowered when their frames would not fit in the server's "
                     "time."),
        click.option("--eviction", type=click.Choice(["idle", "refuse"]), default=d.eviction,
                     show_default=True, help="When full: drop a stream idle for "
                     "--idle-seconds (never an active one), or refuse every newcomer."),
        click.option("--idle-seconds", type=click.FloatRange(0.1, 86400), show_default=True,
                     default=d.idle_seconds, help="A stream silent this long may be evicted."),
        click.option("--rate-limit", type=click.FloatRange(0), default=None,
                     help="Messages per second per sender (0: no limit) [default: derived "
                          "from the measured cost of a frame]."),
        click.option("--burst", type=click.IntRange(1), default=None,
                     help="Messages a sender may send at once above the rate [default: 2 s "
                          "of the rate, at least 64]."),
        click.option("--new-stream-rate", type=click.FloatRange(0.01), show_default=True,
                     default=d.new_stream_rate, help="New streams per second from one host."),
        click.option("--max-frame-ms", type=click.FloatRange(0.1), default=None,
                     help="Settings whose frames cost more (ms, measured when built) are "
                          "refused [default: what a stream's share of the server's time "
                          "allows at the frame rate]."),
        click.option("--max-stream-mb", type=click.FloatRange(0.1), show_default=True,
                     default=d.max_stream_mb, help="Settings whose reconstructor takes more "
                     "memory (MB) are refused."),
        click.option("--max-input", type=click.FloatRange(0, min_open=True),
                     default=d.max_input, show_default=True,
                     help="Input values beyond +-this are refused, as NaN and infinity are."),
        click.option("--secret", envvar="GAITKIT_SECRET", default=None, metavar="TEXT",
                     help="Shared secret that every control message must end with "
                          "('secret TEXT'); also from $GAITKIT_SECRET [default: none]."),
    ]):
        f = opt(f)
    return f


@click.command("serve")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (0.0.0.0 for the network: needs --send-to).")
@click.option("--port", type=click.IntRange(0, 65535), default=9000, show_default=True,
              help="UDP port to listen on (0: any free port, printed).")
@click.option("--send-to", callback=_host_port, metavar="HOST:PORT",
              help="Where output frames, status and errors go [default: back to the sender; "
                   "required when --host is not loopback].")
@_limits
@click_options()
@click.option("--stdin", "use_stdin", is_flag=True,
              help="Read frames as lines of numbers on stdin, write output frames on stdout.")
@click.option("--precision", type=click.IntRange(1, 17), default=9, show_default=True,
              help="Significant digits of the values written in --stdin mode.")
def serve(model_dir, host, port, send_to, max_streams, eviction, idle_seconds, rate_limit,
          burst, new_stream_rate, max_frame_ms, max_stream_mb, max_input, secret, use_stdin,
          precision, **settings):
    """Reconstruct streams of input frames with the model in MODEL_DIR, live.

    \b
    Over OSC/UDP:
      send     /gaitkit/frame [id] x1 ... xD
               /gaitkit/joints [id] name value ...
      receive  /gaitkit/out [id] index label state v1 ... vK
      control  /gaitkit/reset, /gaitkit/flush, /gaitkit/status,
               /gaitkit/config key value (any setting below, by its name
               with underscores)

    With --stdin: one frame per line in, one output frame per line out, and
    the same commands as words.

    Example: gaitkit serve models/ --port 9000 --future 2
    """
    try:
        options = ReconstructorOptions().changed(**cli_values(settings))
        config = serving.ServerConfig(max_streams=max_streams, eviction=eviction,
                                      idle_seconds=idle_seconds, send_to=send_to,
                                      rate_limit=rate_limit, burst=burst,
                                      new_stream_rate=new_stream_rate,
                                      max_frame_ms=max_frame_ms, max_stream_mb=max_stream_mb,
                                      max_input=max_input, secret=secret or None)
    except UsageError as exc:
        raise click.UsageError(str(exc)) from None
    factory = serving.model_dir_factory(model_dir, options)
    if use_stdin:
        counts = serving.serve_stdin(factory, precision=precision,
                                     config=dataclasses.replace(config, rate_limit=0,
                                                                error_rate=0, cpu_share=0,
                                                                config_rate=1000.0))
        if counts["errors"]:
            raise click.ClickException(f"{counts['errors']} of {counts['lines']} input "
                                       "lines were refused (see above)")
        return
    hub = serving.StreamHub(factory, config)
    server = serving.UDPServer(hub, host, port)
    bound = server.address
    dest = f"{send_to[0]}:{send_to[1]}" if send_to else "the sender"
    lim = hub.limits
    click.echo(f"gaitkit serve: listening on {bound[0]}:{bound[1]} (OSC/UDP), "
               f"{hub.input_dim} inputs -> {hub.output_dim} outputs at "
               f"{hub.frame_rate:g} fps, replies to {dest}; a frame costs "
               f"{lim['frame_ms']:.2f} ms: up to {lim['max_streams']} streams, "
               f"{lim['rate_limit']:g} messages/s per sender", err=True)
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
