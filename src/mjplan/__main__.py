"""The ``mjplan`` command's entry point (also ``python -m mjplan``).

It imports :mod:`mjplan.cli` itself, so that a Ctrl-C while the command's modules load
(the first tenth of a second, before :func:`mjplan.cli.main` takes the signals over) is
the same one line and exit status 130 as one during the command, not a traceback of
whichever import it fell in. Nothing is written by then; :func:`mjplan.cli.main` takes
the signals over before it parses the arguments.
"""

from __future__ import annotations

import sys


def console() -> None:
    """Run the ``mjplan`` command and exit with its status."""
    try:
        from mjplan.cli import console as command
    except KeyboardInterrupt:
        sys.stderr.write("mjplan: error: interrupted; nothing was written\n")
        sys.exit(130)
    command()


if __name__ == "__main__":
    console()
