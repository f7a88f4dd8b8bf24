"""The references scored beside one learned rollout file: the trivial predictors and the chaos floor.

:func:`reference_results` rolls every reference (:mod:`fluidmanip.trivial.registry`) out on the episodes and
frames of a learned rollout file and evaluates those rollouts like the model's
(:func:`fluidmanip.evaluation.evaluate.evaluate_file`), so a single file's report shows them beside the model.
"""

from __future__ import annotations

from pathlib import Path

from fluidmanip.data.episodes import EpisodeFile, attr_text
from fluidmanip.errors import DataError
from fluidmanip.evaluation.evaluate import evaluate_file
from fluidmanip.rollout import open_rollouts
from fluidmanip.trivial.registry import reference_rollouts


def reference_results(path: str | Path, out_dir: str | Path, leaks: bool = False, device: str = "cpu") -> dict[str, dict]:
    """Results of every reference on the episodes and frames of the rollout file ``path``, by name.

    Their rollout files (``out_dir/<name>-<stem>.h5``, kept when present) start from the file's source episodes
    (its ``source`` attribute), so they see the same copied frames and controls as the model.
    """
    with open_rollouts(path) as f:
        source = Path(attr_text(f.attrs.get("source", "")))
        names = sorted(f["episodes"])
        frames = min(int(f["episodes"][n]["predicted"].shape[0]) for n in names)
    if not source.is_file():
        raise DataError(f"the episodes {path} was rolled out on ({source}) are missing: the references need them")
    with EpisodeFile(source) as ef:
        index = [ef.names.index(n) for n in names if n in ef.names]
    files = reference_rollouts(source, out_dir, Path(path).stem, frames=frames, episodes=index, device=device)
    return {name: evaluate_file(p, leaks=leaks) for name, p in files.items()}
