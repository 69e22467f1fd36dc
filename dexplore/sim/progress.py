"""Progress lines for the long steps of a run (kernel compilation, world build, CoACD).

Library code reports through the standard ``logging`` logger ``"dexplore"`` (its modules
log to ``dexplore.<module>`` at INFO), so nothing is printed unless a command asks:
:func:`show_progress` sends those records to stderr, one line each, above a tqdm bar if one
is showing.

Warp compiles a module on its first launch (minutes for MuJoCo Warp's on a CPU, once per
kernel cache). It builds each in ``<kernel cache>/<module>_p<pid>_t<thread>`` and renames it
into place when done, so :class:`KernelCompileProgress`, a thread watching the cache folder
for this process's build folders, sees every compilation start and finish without touching
Warp's internals.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
import threading
import time
from pathlib import Path

__all__ = ["KernelCompileProgress", "progress_on_stderr", "show_progress"]

_log = logging.getLogger(__name__)

_BUILD_DIR = re.compile(r"_p\d+_t\d+$")
"""Suffix of the folder Warp builds a module in before renaming it into place."""


class _StderrLines(logging.Handler):
    def __init__(self, prefix: str):
        super().__init__(logging.INFO)
        self.prefix = prefix

    def emit(self, record: logging.LogRecord) -> None:
        line = f"{self.prefix}: {record.getMessage()}"
        try:
            from tqdm import tqdm

            tqdm.write(line, file=sys.stderr)
        except ImportError:
            print(line, file=sys.stderr, flush=True)


def show_progress(prefix: str) -> logging.Handler:
    """Print the ``dexplore`` loggers' INFO records on stderr as ``"<prefix>: <message>"``
    (replacing an earlier call's handler). Returns the handler."""
    root = logging.getLogger("dexplore")
    for old in [h for h in root.handlers if isinstance(h, _StderrLines)]:
        root.removeHandler(old)
    handler = _StderrLines(prefix)
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    return handler


@contextlib.contextmanager
def progress_on_stderr(prefix: str, enabled: bool = True):
    """:func:`show_progress` for the duration of a ``with`` block (a no-op when not
    ``enabled``); the handler and the logger's level are put back afterwards."""
    if not enabled:
        yield None
        return
    root = logging.getLogger("dexplore")
    level, handlers = root.level, list(root.handlers)
    handler = show_progress(prefix)
    try:
        yield handler
    finally:
        root.removeHandler(handler)
        for old in handlers:
            if old not in root.handlers:
                root.addHandler(old)
        root.setLevel(level)


class KernelCompileProgress:
    """Context manager: while open, report this process's Warp kernel compilations (INFO).

    A burst of compilation prints ``compiling Warp kernels (first run only, cached in DIR)...``
    (``compiling more Warp kernels...`` for later bursts) when its first module starts,
    ``... N kernel modules compiled, M compiling, T s`` every ``every_s`` seconds, and
    ``compiled N kernel modules in T s`` once no build has been running for ``quiet_s``
    seconds (or at exit); N counts the module folders that appeared in the cache meanwhile.
    Nothing is printed when every module comes from the cache.

    Args:
        every_s: seconds between progress lines within a burst.
        poll_s: seconds between looks at the cache folder.
        quiet_s: seconds without a running build that end a burst.
        cache_dir: the Warp kernel cache (default: ``warp.config.kernel_cache_dir`` after
            ``warp.init()``).
    """

    def __init__(self, every_s: float = 20.0, poll_s: float = 0.5, quiet_s: float = 10.0,
                 cache_dir: str | Path | None = None):
        self.every_s, self.poll_s, self.quiet_s = every_s, poll_s, quiet_s
        self._cache_dir = cache_dir
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.total_modules = 0
        """Module folders added to the cache during this process's compilations."""
        self.total_s = 0.0
        """Seconds spent in bursts of compilation while the context was open."""
        self._bursts = 0

    def __enter__(self) -> "KernelCompileProgress":
        if self._cache_dir is None:
            import warp as wp

            wp.init()
            self._cache_dir = wp.config.kernel_cache_dir
        self.cache_dir = Path(self._cache_dir)
        self._tag = f"_p{os.getpid()}_t"
        self._thread = threading.Thread(target=self._watch, name="warp-compile-progress", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    def _scan(self) -> tuple[set[str], set[str]]:
        """(modules this process is building, finished module folders in the cache)."""
        try:
            with os.scandir(self.cache_dir) as entries:
                names = [e.name for e in entries]
        except OSError:
            return set(), set()
        building = {n.split(self._tag)[0] for n in names if self._tag in n}
        return building, {n for n in names if not _BUILD_DIR.search(n)}

    def _watch(self) -> None:
        start = last_line = last_busy = None
        before: set[str] = set()
        while True:
            stopping = self._stop.wait(self.poll_s)
            now = time.monotonic()
            building, finished = self._scan()
            if building:
                if start is None:
                    start = last_line = now
                    if self._bursts == 0:
                        _log.info(f"compiling Warp kernels (first run only, cached in {self.cache_dir})...")
                    else:
                        _log.info("compiling more Warp kernels...")
                    self._bursts += 1
                last_busy = now
            if start is not None:
                done = len(finished - before)
                if building and now - last_line >= self.every_s:
                    last_line = now
                    _log.info(f"... {done} kernel modules compiled, {len(building)} compiling, "
                              f"{now - start:.0f} s")
                if not building and (stopping or now - last_busy >= self.quiet_s):
                    self.total_modules += done
                    self.total_s += last_busy - start
                    _log.info(f"compiled {done} kernel modules in {last_busy - start:.0f} s")
                    start = None
            if start is None:
                before = finished
            if stopping:
                return
