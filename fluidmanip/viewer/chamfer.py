"""The per-frame Chamfer curve of a rollout, computed in the background while the viewer runs.

At 16K particles one frame's Chamfer distance (two k-d tree queries) takes tens of milliseconds,
so a 415-frame curve takes seconds: the viewer starts at once and the curve fills in.
:class:`ChamferCurve` owns its thread and its own frame readers (a reader is not thread-safe);
``values`` ``[T]`` holds millimetres, NaN where not computed yet. ``on_progress(values)`` is
called about every ``report_s`` seconds and once at the end, from the worker thread.
The distance is :func:`fluidmanip.evaluation.metrics.chamfer`, the one the evaluation reports.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from fluidmanip.data.trajectories import FrameReader
from fluidmanip.evaluation.metrics import chamfer


class ChamferCurve:
    def __init__(self, truth: FrameReader, predicted: FrameReader, frames: int,
                 on_progress: Callable[[np.ndarray], None] | None = None, report_s: float = 1.0):
        self.truth, self.predicted = truth, predicted
        self.values = np.full(frames, np.nan)
        self._on_progress = on_progress
        self._report_s = report_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="chamfer-curve", daemon=True)

    def start(self) -> "ChamferCurve":
        self._thread.start()
        return self

    def cancel(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    @property
    def done(self) -> bool:
        return not np.isnan(self.values).any()

    def _run(self) -> None:
        last = time.perf_counter()
        for t in range(len(self.values)):
            if self._stop.is_set():
                return
            self.values[t] = 1000.0 * chamfer(self.predicted[t], self.truth[t])
            if self._on_progress is not None and time.perf_counter() - last > self._report_s:
                last = time.perf_counter()
                self._on_progress(self.values)
        if self._on_progress is not None and not self._stop.is_set():
            self._on_progress(self.values)
