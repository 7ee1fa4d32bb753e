"""Signal dispositions for the command-line children the tests start."""

from __future__ import annotations

import signal


def restore_interrupts() -> None:
    """In a child before it runs: SIGINT and SIGQUIT get their default action back.

    A test run started in the background of a non-interactive shell (``cmd &``)
    inherits them ignored, and Python then installs no KeyboardInterrupt handler: the
    command would never see Ctrl-C. Use as ``preexec_fn`` (or call from one).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)
