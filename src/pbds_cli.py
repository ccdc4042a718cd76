"""Entry point of the ``pbds`` command.

It installs the interrupt handler before importing pbds (which imports JAX: a second or two),
so that Ctrl-C at any moment exits with status 130 and the one line ``pbds: interrupted``;
``pbds.cli.main`` then takes over interrupts for the command itself.
"""

import os
import signal
import sys


def _interrupted(signum, frame):
    os.write(2, b"pbds: interrupted\n")
    os._exit(130)


def main() -> int:
    signal.signal(signal.SIGINT, _interrupted)
    from pbds.cli import main as run

    return run()


if __name__ == "__main__":
    sys.exit(main())
