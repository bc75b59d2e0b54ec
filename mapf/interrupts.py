"""Ctrl-C and SIGTERM the same way in every command: stop, say what stopped, exit 130.

A job manager's stop (SIGTERM) ends a command as Ctrl-C does, with a KeyboardInterrupt:

    with sigterm_as_keyboard_interrupt():
        work()

Library code that stops cleanly on one (what is finished is kept) raises
`Interrupted("round 2's fit stopped at step 300")`; it never exits the process. A command's
entry point runs its work with `run_interruptible`, which turns an `Interrupted`, or a
KeyboardInterrupt at any moment (before the first line, after the last shard, in a summary),
into one line on stderr,

    interrupted: <what>; re-run the same command to continue

and exit code 130 (128 + SIGINT, as a shell reports Ctrl-C). `pipeline` does so for all its
commands. To adopt it in another command (training fit, training evaluate): return
`run_interruptible(lambda: work(args), "training fit")` from its `main`, and replace its own
swap of the SIGTERM handler by `sigterm_as_keyboard_interrupt()`; a handler that must finish
something first (training/callbacks.py writes the last checkpoint) stays, and raises
KeyboardInterrupt or `Interrupted` once it has.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from typing import Any, Callable, Iterator, TextIO

EXIT_INTERRUPTED = 130


class Interrupted(Exception):
    """Work stopped cleanly by Ctrl-C or SIGTERM; the message says what stopped."""


@contextlib.contextmanager
def sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """Inside the block, SIGTERM raises KeyboardInterrupt as Ctrl-C does (the main thread's)."""
    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_interruptible(work: Callable[[], int], what: str, err: TextIO | None = None) -> int:
    """`work()`'s exit code; an interrupt at any moment is one line on stderr naming `what` (or
    the `Interrupted`'s own message) and EXIT_INTERRUPTED."""
    try:
        with sigterm_as_keyboard_interrupt():
            return work()
    except Interrupted as error:
        what = str(error)
    except KeyboardInterrupt:
        pass
    print(f"interrupted: {what}; re-run the same command to continue", file=err or sys.stderr)
    return EXIT_INTERRUPTED
