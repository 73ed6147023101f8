"""The ``mmbvel`` command: one small module per subcommand, heavy imports inside each."""

from __future__ import annotations

import argparse
import sys

from .. import __version__

_DESCRIPTION = """\
Vehicle velocity from one modulated-motion-blur (MMB) camera frame
(Lee, Kim & Kim 2017, IEEE Trans. Veh. Technol.).

Units and signs: x is the image column (to the right), y the image row
(downward). u >= 0 is the ground's speed along +x, v its speed along +y
(positive: the pattern moves down the image). u, v and their sigmas come out
in the unit you give vc in (km/h in, km/h out); exposure time and camera
scale are not needed. Slopes: m1 = (vc + v)/u, m2 = (v - vc)/u.
"""

# subcommand modules of this package, in the order --help lists them
_COMMANDS = ("estimate", "sensor", "calibrate", "calibrate_stroke", "simulate", "simulate_drive", "track", "batch", "view", "evaluate", "design", "dbc", "demo", "bench", "paper")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmbvel", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"mmbvel {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import importlib
    import importlib.util

    for name in _COMMANDS:
        # a command whose module is not written yet is left out; any error inside one surfaces
        if importlib.util.find_spec(f"{__package__}.{name}") is None:
            continue
        importlib.import_module(f"{__package__}.{name}").add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Entry point; returns the exit status (0 ok, 1 unreadable input, 2 bad arguments)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except UsageError as exc:
        print(f"mmbvel {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (`| head`): stop quietly, and keep Python from failing again at exit
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


class UsageError(Exception):
    """A user mistake in the arguments: printed as one line, exit status 2."""


if __name__ == "__main__":  # pragma: no cover
    # run as the package's module, not as __main__: the commands raise mmbvel.cli.main.UsageError, which a
    # second copy of this module (this one, as __main__) would not catch
    from mmbvel.cli.main import main as _main

    sys.exit(_main())
