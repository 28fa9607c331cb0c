"""The UDP transport of ``gaitkit serve``: one socket, one thread, and a builder.

:class:`UDPServer` runs a selector loop around a
:class:`~gaitkit.realtime.protocol.StreamHub`: it reads at most
:data:`READ_BATCH` datagrams, hands them to the hub (which checks them and
queues their work per stream), then does one round of the streams' work,
one message per stream (round-robin), and sends the replies.  New
settings of a stream are built off the frame path (in a worker process,
:class:`~gaitkit.realtime.factory.BuildWorker`, or else a thread) and
swapped in by the loop between frames.  :func:`parse_host_port` reads
``HOST:PORT``.

Each address that owns a stream gets its own socket, bound to the same
port (``SO_REUSEADDR``) and connected to that address: the kernel then
delivers that sender's datagrams to their own receive buffer, so a flood
from anyone else (which fills the shared socket's buffer) can neither
delay nor drop them; the loop reads every owner's socket, then a batch of
the shared one.  (Another local process could bind the same port the same
way; the server is for machines whose users are trusted.)

Replies go to the source address of the datagram, which anyone can forge;
so a server bound to an address other than loopback needs ``send_to``
(one fixed destination for every reply), and refuses to start without.
"""
from __future__ import annotations

import ipaddress
import queue
import selectors
import socket
import sys
import threading
import time

from gaitkit.errors import UsageError
from gaitkit.realtime.factory import BuildWorker

__all__ = ["UDPServer", "parse_host_port", "is_loopback", "READ_BATCH"]

#: Datagrams read from the shared socket between two rounds of stream work.
READ_BATCH = 64
#: Datagrams read from each stream owner's socket per round (a round
#: handles one message per stream; more would only wait, or be refused).
PEER_READ = 4
#: Messages read from each owner's socket per round at most.
PEER_MESSAGES = 64
#: Datagrams per second read from the shared socket at most: a flood there
#: costs the server at most this many refusals (~7 us each) a second, the
#: kernel drops the rest.  Streams' owners have their own sockets.
SHARED_READ_RATE = 20000.0
_MAX_DATAGRAM = 65536


def is_loopback(host: str) -> bool:
    """True when `host` names this machine only (127.0.0.0/8, ::1, localhost)."""
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def parse_host_port(text: str, default_host: str = "127.0.0.1") -> tuple:
    """``"HOST:PORT"`` or ``"PORT"`` -> (host, port).

    Raises
    ------
    UsageError
    """
    host, sep, port = str(text).rpartition(":")
    if not sep:
        host = default_host
    try:
        number = int(port)
    except ValueError:
        raise UsageError(f"expected HOST:PORT, got {text!r}") from None
    if not 0 <= number <= 65535:
        raise UsageError(f"a UDP port is 0..65535, got {number}")
    return (host or default_host, number)


class UDPServer:
    """One UDP socket, a selector loop and a builder thread around a hub.

    Parameters
    ----------
    hub : StreamHub
    host : str
        Address to bind (``127.0.0.1`` for this machine only, ``0.0.0.0``
        for the network: then the hub's ``send_to`` must be set).
    port : int
        0 picks a free port (see :attr:`address`).
    build_process : bool
        Build new settings in a worker process (when the hub's factory is a
        :class:`~gaitkit.realtime.factory.ReconstructorFactory` of a model
        folder), so that building never holds this process' interpreter
        lock; else in a thread.

    Examples
    --------
    >>> server = UDPServer(hub, "127.0.0.1", 0)          # doctest: +SKIP
    >>> thread = server.serve_in_thread()                 # doctest: +SKIP
    >>> server.stop(); thread.join()                      # doctest: +SKIP
    """

    def __init__(self, hub, host: str = "127.0.0.1", port: int = 9000, *,
                 build_process: bool = True):
        if not is_loopback(host) and hub.config.send_to is None:
            raise UsageError(f"listening on {host} (not loopback) needs --send-to HOST:PORT: "
                             "replies to a datagram's source address, which anyone can "
                             "forge, would let others aim this server's replies at a third "
                             "party")
        self.hub = hub
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise UsageError(f"cannot listen on {host}:{port}: {exc}") from None
        self._sock.setblocking(False)
        self._peers: dict = {}      # owner address -> its connected socket
        self._owners_version = -1
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stopping = threading.Event()
        self._closed = False
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        hub.start_build = self._start_build
        # new settings are built in a worker process when the factory can say
        # where its model is (see BuildWorker), else in a thread
        self._build_process = build_process and getattr(hub.factory, "model_dir", None)
        self._worker = None

    @property
    def address(self) -> tuple:
        """The bound (host, port)."""
        return self._sock.getsockname()

    # ------------------------------------------------------------ builder
    def _start_build(self, stream, job) -> None:
        self._jobs.put((stream, job))

    def _builder(self) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            stream, job = item
            if self._worker is not None and job.settings is not None:
                try:
                    result = job.result(self._worker.build(
                        job.settings, job.limit, self.hub.config.max_stream_mb * 1e6))
                except Exception as exc:  # noqa: BLE001 -- reported to the sender
                    result = job.result(exc)
            else:
                result = job.run()
            self._done.put((stream, result))
            self._wake()

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\x00")
        except OSError:  # full (already woken) or closed
            pass

    # ------------------------------------------------------------ owners' sockets
    def _sync_peers(self, selector) -> None:
        """One connected socket per stream owner (opened and closed as streams come and go)."""
        self._owners_version = self.hub.owners_version
        owners = {a for a in self.hub.owners() if isinstance(a, tuple) and len(a) == 2}
        for addr in list(self._peers):
            if addr not in owners:
                peer = self._peers.pop(addr)
                selector.unregister(peer)
                peer.close()
        for addr in owners - set(self._peers):
            peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                peer.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                peer.bind(self._sock.getsockname())
                peer.connect(addr)
            except OSError:  # e.g. no route: that sender is read from the shared socket
                peer.close()
                continue
            peer.setblocking(False)
            self._peers[addr] = peer
            selector.register(peer, selectors.EVENT_READ, addr)

    def _read(self, sock, n, addr=None) -> int:
        """Read and hand over at most `n` datagrams (and, from an owner, at most
        :data:`PEER_MESSAGES` messages: a bundle counts as its messages)."""
        hub = self.hub
        counters = hub.counters
        first = counters["messages"]
        for k in range(n):
            if addr is not None and counters["messages"] - first >= PEER_MESSAGES:
                return k
            try:
                if addr is None:
                    data, source = sock.recvfrom(_MAX_DATAGRAM)
                else:
                    data, source = sock.recv(_MAX_DATAGRAM), addr
            except (BlockingIOError, InterruptedError):
                return k
            except OSError:  # e.g. an ICMP error reported late
                continue
            self._send(hub.receive(data, source))
        return n

    # ------------------------------------------------------------ loop
    def _send(self, replies) -> None:
        sock, peers = self._sock, self._peers
        for datagram, dest in replies:
            try:
                peer = peers.get(dest)
                if peer is not None:
                    peer.send(datagram)
                else:
                    sock.sendto(datagram, dest)
            except OSError:  # full send buffer, unreachable host: UDP drops
                self.hub.counters["send_errors"] += 1

    def serve_forever(self) -> None:
        """Receive, handle and answer datagrams until :meth:`stop` is called."""
        selector = selectors.DefaultSelector()
        selector.register(self._sock, selectors.EVENT_READ)
        selector.register(self._wake_r, selectors.EVENT_READ)
        if self._build_process and self._worker is None:
            self._worker = BuildWorker(self.hub.factory, self.hub._probe)
        builder = threading.Thread(target=self._builder, name="gaitkit-build", daemon=True)
        builder.start()
        sock, hub = self._sock, self.hub
        self._owners_version = -1
        # the builder thread holds the interpreter lock between numpy calls: hand
        # it back to the frame path within 1 ms rather than Python's 5 ms
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, 0.001))
        budget, stamp, shared_on = READ_BATCH, time.monotonic(), True
        try:
            while not self._stopping.is_set():
                now = time.monotonic()
                budget = min(READ_BATCH, budget + (now - stamp) * SHARED_READ_RATE)
                stamp = now
                if shared_on != (budget >= 1):   # the shared socket waits for its budget
                    shared_on = budget >= 1
                    if shared_on:
                        selector.register(sock, selectors.EVENT_READ)
                    else:
                        selector.unregister(sock)
                timeout = 0.0 if hub.has_work() else 1.0 if shared_on else \
                    (1 - budget) / SHARED_READ_RATE
                selector.select(timeout=timeout)
                try:
                    while self._wake_r.recv(4096):
                        pass
                except (BlockingIOError, InterruptedError):
                    pass
                while True:
                    try:
                        stream, result = self._done.get_nowait()
                    except queue.Empty:
                        break
                    self._send(hub.finish_build(stream, result))
                # every stream owner's own socket (as much as its queue takes: the
                # rest waits in that socket's buffer), then a batch of the shared one
                for addr, peer in list(self._peers.items()):
                    self._read(peer, max(1, min(PEER_READ, hub.free_queue(addr))), addr)
                if shared_on:
                    budget -= self._read(sock, int(budget))
                # one round: one message of every stream that has work
                for _ in range(hub.n_ready):
                    self._send(hub.run_one())
                if hub.owners_version != self._owners_version:
                    self._sync_peers(selector)
        finally:
            self._jobs.put(None)
            builder.join(timeout=5)
            if self._worker is not None:
                self._worker.close()
                self._worker = None
            selector.close()
            for peer in self._peers.values():
                peer.close()
            self._peers.clear()
            sys.setswitchinterval(switch)

    def serve_in_thread(self) -> threading.Thread:
        """Start :meth:`serve_forever` in a daemon thread and return it."""
        thread = threading.Thread(target=self.serve_forever, name="gaitkit-serve", daemon=True)
        thread.start()
        return thread

    def stop(self) -> None:
        """End :meth:`serve_forever` (from any thread or a signal handler)."""
        self._stopping.set()
        self._wake()

    def close(self) -> None:
        """Close the sockets."""
        if not self._closed:
            self._closed = True
            for s in (self._sock, self._wake_r, self._wake_w):
                s.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        self.close()
