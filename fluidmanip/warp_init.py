"""Warp initialisation without its native start-up noise.

On machines without a CUDA driver Warp's native library prints a warning to the process's stderr
(file descriptor 2) on every start; it is expected here (CPU runs) and would bury the command
line's one-line error messages, so it is discarded. Real errors still raise exceptions.
"""

from __future__ import annotations

import os
import sys

import warp as wp

_done = False


def init() -> None:
    global _done
    if _done:
        return
    wp.config.quiet = True  # older Warp releases
    wp.config.log_level = wp.LOG_WARNING  # no start-up banner or per-module load lines
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        wp.init()
    else:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)
    _done = True
