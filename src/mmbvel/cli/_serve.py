"""The live view's flags (``--serve [HOST:]PORT``, ``--token``) for ``track`` and ``view``, and starting it."""

from __future__ import annotations

import sys

SERVE_HELP = ("serve a live view of the run at http://HOST:PORT/ (HOST 127.0.0.1 unless named; a host that is not "
              "a loopback address needs a token, printed with the address; port 0 picks a free one)")


def add_serve_options(p, *, default: str | None = None) -> None:
    """``--serve [HOST:]PORT`` (None: off, or ``default``) and ``--token TOKEN`` on the parser ``p``."""
    p.add_argument("--serve", metavar="[HOST:]PORT", default=default,
                   help=SERVE_HELP + (f" (default {default})" if default else ""))
    p.add_argument("--token", metavar="TOKEN", help="the token every request to the live view must carry "
                   "(default: a random one for a host that is not a loopback address, none on 127.0.0.1)")


def start_server(args, state, command: str, *, window: float = 60.0):
    """The :class:`~mmbvel.live.LiveServer` of ``--serve`` for ``state``, listening; its address printed.

    ``window`` is the seconds of rows a new viewer gets for its plots.

    Raises
    ------
    UsageError
        For a bad ``[HOST:]PORT``, an empty token, or an address that cannot
        be listened on (a port in use).
    """
    from ..live import LiveServer, parse_address
    from .main import UsageError

    try:
        host, port = parse_address(args.serve)
        server = LiveServer(state, host=host, port=port, token=args.token if args.token is not None else "auto",
                            window=window)
    except ValueError as exc:
        raise UsageError(f"--serve {args.serve}: {exc}") from None
    try:
        server.start()
    except OSError as exc:
        raise UsageError(f"--serve {args.serve}: cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    print(f"mmbvel {command}: live view at {server.url}", file=sys.stderr, flush=True)
    if server.token and args.token is None:
        print(f"mmbvel {command}: note: the view's token is {server.token} (every request needs it)",
              file=sys.stderr, flush=True)
    return server


def serve_until_stopped(server, command: str) -> None:
    """Keep serving the finished run until Ctrl-C, then stop the server."""
    try:
        print(f"mmbvel {command}: serving {server.url}; press Ctrl-C to stop serving", file=sys.stderr, flush=True)
        server.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
