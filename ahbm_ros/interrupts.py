"""
Ctrl-C and SIGTERM for the ``ahbm`` command: both unwind the command as an exception.

Within :func:`unwinding` (``ahbm_ros.cli.main`` wraps every command in it) SIGINT raises
KeyboardInterrupt and SIGTERM raises :class:`Terminated` in the main thread, so every
``finally`` and context manager runs: temporary folders are removed, a run folder is
never left half-written, and the CLI exits 130 or 143 with one line, no traceback.

A signal that arrives while a module is being imported is held until the import is
done, then raised: an exception thrown into an import can break the module for good
(an extension module's "initialization failed", a fatal error at exit) or be swallowed
by an import-lock callback, so the signal would be lost.  The commands import their
heavy modules (numpy, numba, matplotlib, rclpy) when they start, so this covers the
first second of every command.
"""
import _thread
import contextlib
import signal
import threading

STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}   # exit status after each signal
RETRY_S = 0.01   # a held signal is tried again this often while the import runs
_IMPORT_FILES = ('<frozen importlib._bootstrap>', '<frozen importlib._bootstrap_external>')
_held = set()    # signals waiting for an import to finish


class Terminated(BaseException):
    """SIGTERM arrived: unwinds the command like Ctrl-C, so no half-written output is left."""


def _importing(frame):
    """Return whether ``frame`` (or a caller) runs in the import machinery."""
    while frame is not None:
        if frame.f_code.co_filename in _IMPORT_FILES:
            return True
        frame = frame.f_back
    return False


def _exception(signum):
    """Return the exception a signal raises: KeyboardInterrupt or Terminated."""
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _deliver_later(signum):
    """Deliver a held signal again (timer thread) to whatever handles it by then."""
    if signum not in _held:
        return      # the block ended and raised it
    if signal.getsignal(signum) is not _handler:
        _held.discard(signum)   # someone else handles it now (or ignores it): theirs
    _thread.interrupt_main(signum)


def _handler(signum, frame):
    """Raise the signal's exception, or hold the signal while a module is imported."""
    if _importing(frame):
        _held.add(signum)
        timer = threading.Timer(RETRY_S, _deliver_later, (signum,))
        timer.daemon = True
        timer.start()
        return
    _held.clear()
    raise _exception(signum)


@contextlib.contextmanager
def unwinding():
    """
    Within the block, SIGINT raises KeyboardInterrupt and SIGTERM raises Terminated.

    Main thread only (elsewhere the block runs unchanged); the previous handlers are
    restored at the end.  A signal held for an import that is still pending when the
    block ends is raised then.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in STATUS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        pending = sorted(_held)
        _held.clear()
    if pending:
        raise _exception(pending[0])


@contextlib.contextmanager
def noted():
    """
    Within the block, SIGINT and SIGTERM are only noted in the list it yields, not raised.

    For code that stops on a signal by itself: rclpy's handler, installed by rclpy.init
    inside the block, chains to this one and shuts the executor down cleanly, where an
    exception thrown into an executor callback would come out as a RuntimeError.  The
    block checks the list for a signal that came before rclpy was up.  Main thread only.
    """
    seen = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous = {s: signal.signal(s, lambda signum, _frame: seen.append(signum))
                for s in STATUS}
    try:
        yield seen
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
