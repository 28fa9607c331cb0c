"""The UDP transport of ``gaitkit serve``: one socket, one thread, and a builder.

:class:`UDPServer` runs a selector loop around a
:class:`~gaitkit.realtime.protocol.StreamHub`: it reads at most
:data:`READ_BATCH` datagrams, hands them to the hub (which checks them and
queues their work per stream), then does one round of the streams' work,
one message per stream (round-robin), and sends the replies.  New
settings of a stream are built by a second thread, off the frame path,
and swapped in by the loop between frames.  :func:`parse_host_port` reads
``HOST:PORT``.

Replies go to the source address of the datagram, which anyone can forge;
so a server bound to an address other than loopback needs ``send_to``
(one fixed destination for every reply), and refuses to start without.
"""
from __future__ import annotations

import ipaddress
import queue
import selectors
import socket
import threading

from gaitkit.errors import UsageError

__all__ = ["UDPServer", "parse_host_port", "is_loopback", "READ_BATCH"]

#: Datagrams read between two rounds of stream work.
READ_BATCH = 64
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

    Examples
    --------
    >>> server = UDPServer(hub, "127.0.0.1", 0)          # doctest: +SKIP
    >>> thread = server.serve_in_thread()                 # doctest: +SKIP
    >>> server.stop(); thread.join()                      # doctest: +SKIP
    """

    def __init__(self, hub, host: str = "127.0.0.1", port: int = 9000):
        if not is_loopback(host) and hub.config.send_to is None:
            raise UsageError(f"listening on {host} (not loopback) needs --send-to HOST:PORT: "
                             "replies to a datagram's source address, which anyone can "
                             "forge, would let others aim this server's replies at a third "
                             "party")
        self.hub = hub
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise UsageError(f"cannot listen on {host}:{port}: {exc}") from None
        self._sock.setblocking(False)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stopping = threading.Event()
        self._closed = False
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        hub.start_build = self._start_build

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
            self._done.put((stream, job()))
            self._wake()

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\x00")
        except OSError:  # full (already woken) or closed
            pass

    # ------------------------------------------------------------ loop
    def _send(self, replies) -> None:
        sock = self._sock
        for datagram, dest in replies:
            try:
                sock.sendto(datagram, dest)
            except OSError:  # full send buffer, unreachable host: UDP drops
                self.hub.counters["send_errors"] += 1

    def serve_forever(self) -> None:
        """Receive, handle and answer datagrams until :meth:`stop` is called."""
        selector = selectors.DefaultSelector()
        selector.register(self._sock, selectors.EVENT_READ)
        selector.register(self._wake_r, selectors.EVENT_READ)
        builder = threading.Thread(target=self._builder, name="gaitkit-build", daemon=True)
        builder.start()
        sock, hub = self._sock, self.hub
        try:
            while not self._stopping.is_set():
                selector.select(timeout=0.0 if hub.has_work() else 1.0)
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
                for _ in range(READ_BATCH):
                    try:
                        data, addr = sock.recvfrom(_MAX_DATAGRAM)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:  # e.g. an ICMP error reported late
                        continue
                    self._send(hub.receive(data, addr))
                # one round: one message of every stream that has work
                for _ in range(hub.n_ready):
                    self._send(hub.run_one())
        finally:
            self._jobs.put(None)
            builder.join(timeout=5)
            selector.close()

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
