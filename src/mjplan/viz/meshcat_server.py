"""The meshcat server mjplan starts: bound to one host, and gone when its parent is.

meshcat's own server (``meshcat.servers.zmqserver``) binds its ZeroMQ socket to
127.0.0.1 but its web server to every interface, although the address it prints is
127.0.0.1; and it runs in a session of its own, so it outlives a parent that is killed.
This module runs the same bridge with the web server bound to the host asked for
(default loopback) and, on Linux, asks the kernel to end it when its parent ends.

Run as ``python -m mjplan.viz.meshcat_server --host HOST --parent PID``; it prints
``zmq_url=...`` and ``web_url=...`` on stdout, one line each, as meshcat's does.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import signal
import sys
from typing import Any

from meshcat.servers.zmqserver import ZMQWebSocketBridge

_PR_SET_PDEATHSIG = 1


class _HostBridge(ZMQWebSocketBridge):
    """meshcat's bridge, its web server listening on ``self.host`` only."""

    def make_app(self) -> Any:
        app = super().make_app()
        listen, host = app.listen, self.host

        def listen_on_host(port: int, **kwargs: Any) -> Any:
            return listen(port, address=host, **kwargs)

        app.listen = listen_on_host
        return app


def _die_with(parent: int) -> None:
    """End this process when ``parent`` ends (Linux), or now if it already has."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        sys.exit(1)


def main(argv: list[str] | None = None) -> None:
    """Start the bridge, print its two URLs, and serve until terminated."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--parent", type=int, required=True)
    args = parser.parse_args(argv)
    _die_with(args.parent)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    bridge = _HostBridge(host=args.host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads stdout from here on: a full pipe must never block the server
    sys.stdout = sys.stderr
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":  # pragma: no cover - run as a subprocess
    main()
