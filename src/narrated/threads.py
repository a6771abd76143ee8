"""Background threads that fail with the machine's error (a full disk under TensorBoard's event writer) report it
as the command's own one-line error, never as a thread traceback mixed into the output.

TensorBoard's `SummaryWriter` (used directly by `pretrain` / `finetune` and through SB3's logger by
`train-policy`) writes its events from a daemon thread. When the disk fills up, that thread dies with an
`OSError`; Python prints "Exception in thread ..." and its traceback at once, and the main thread raises the
same error only at its next write. Inside `thread_errors` such an `OSError` is kept instead of printed: the
main thread's own raise (or `ThreadErrors.raise_first` after the command, if the main thread never wrote
again) carries it to the CLI's error line. Any other exception of a thread is printed as before (a bug).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator


class ThreadErrors:
    """The OS errors background threads died of within a `thread_errors` block, in order."""

    def __init__(self) -> None:
        self.errors: list[OSError] = []

    def raise_first(self) -> None:
        """Raise the first kept error (a command whose logs could not be written has not succeeded)."""
        if self.errors:
            raise self.errors[0]


@contextlib.contextmanager
def thread_errors() -> Iterator[ThreadErrors]:
    """Within this block a thread other than the main one that dies of an `OSError` is not printed but kept;
    the previous `threading.excepthook` comes back afterwards."""
    kept = ThreadErrors()
    previous = threading.excepthook

    def hook(args: threading.ExceptHookArgs) -> None:
        if isinstance(args.exc_value, OSError) and args.thread is not threading.main_thread():
            kept.errors.append(args.exc_value)
            return
        previous(args)

    threading.excepthook = hook
    try:
        yield kept
    finally:
        threading.excepthook = previous


def close_quietly(writer) -> None:
    """Close a TensorBoard writer on the way out of a failed run: its thread is stopped and joined, and a second
    error from its last flush (the disk is still full) gives way to the error already on its way."""
    if writer is not None:
        with contextlib.suppress(OSError):
            writer.close()
