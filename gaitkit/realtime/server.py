"""``gaitkit serve``: realtime reconstruction over OSC/UDP, or lines on stdin.

The server is four modules, one concern each; this one gathers their
public names (and is the import path the command uses):

* :mod:`gaitkit.realtime.protocol`: the command table, the streams, the
  limits and ownership (:class:`StreamHub`, :class:`ServerConfig`), no
  sockets;
* :mod:`gaitkit.realtime.udp`: the UDP transport (:class:`UDPServer`,
  :func:`parse_host_port`);
* :mod:`gaitkit.realtime.stdin`: the plain-text transport
  (:func:`serve_stdin`);
* :mod:`gaitkit.realtime.factory`: the reconstructors of one model folder
  (:func:`model_dir_factory`);

and :mod:`gaitkit.realtime.osc` is the OSC codec.  The settings a sender
may change are those of
:class:`gaitkit.realtime.options.ReconstructorOptions` (:data:`CONFIG_KEYS`).
"""
from __future__ import annotations

from gaitkit.realtime.factory import ReconstructorFactory, model_dir_factory
from gaitkit.realtime.options import SETTINGS
from gaitkit.realtime.options import parse_value as config_value
from gaitkit.realtime.protocol import (
           COMMANDS,
           ERROR_CODES,
           ServerConfig,
           StreamHub,
           derived_limits,
           status_pairs,
)
from gaitkit.realtime.stdin import serve_stdin
from gaitkit.realtime.udp import UDPServer, is_loopback, parse_host_port

__all__ = ["ServerConfig", "StreamHub", "UDPServer", "ReconstructorFactory",
           "model_dir_factory", "parse_host_port", "is_loopback", "serve_stdin",
           "ERROR_CODES", "COMMANDS", "CONFIG_KEYS", "config_value", "status_pairs",
           "derived_limits"]

#: The settings ``/gaitkit/config`` (and stdin ``config``) may change.
CONFIG_KEYS = tuple(SETTINGS)
