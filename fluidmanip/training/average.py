"""Weight averaging of checkpoints trained from one start (a "model soup", Wortsman et al. 2022).

Runs warm-started from the same checkpoint with the same options but different seeds may end in one
basin, where their weights can be averaged entry by entry. Whether they do is measured, not assumed: two
seeds of the Table 1 Full model restarted 2000 steps at 3e-4 average to a model further off than either
(results/recipe/README.md, round 19). Runs that did not share a start are not in one basin, and
their average is not a model: the normalizer statistics (fitted once and carried by warm starts) must
be identical, which is how a shared start is recognised.

The averaged checkpoint carries the first input's variant, model arguments, graph settings and config
plus the list of inputs and their weights; it holds no optimizer state or random generators, so it can
be rolled out, evaluated, shipped or used as ``init_from``, but not resumed.
"""

from __future__ import annotations

from pathlib import Path

import torch

from fluidmanip import checkpoint
from fluidmanip.errors import DataError

# Entries a checkpoint must share with the others for its weights to be averaged with theirs.
SHARED = ("variant", "model_args", "graph")


def _plain(value):
    """Tuples as lists, as a checkpoint's nested entries may hold either."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _buffer_names(variant: str, model_args: dict) -> set[str]:
    """State-dict names of the model's buffers (normalizer statistics), which averaging copies, never mixes."""
    from fluidmanip.models.registry import build_model

    model = build_model(variant, **model_args)
    return {name for name, _ in model.named_buffers()}


def average_checkpoints(paths: list[str | Path], weights: list[float] | None = None) -> dict:
    """The checkpoint whose weights are the (``weights``-weighted, default uniform) mean of ``paths``' weights.

    Every input must have the same variant, model arguments, graph settings and tensor names and shapes, and
    identical buffers (normalizer statistics): otherwise :class:`DataError` names the first that differs.
    """
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise DataError("averaging needs at least two checkpoints; give them comma-separated")
    if weights is None:
        weights = [1.0] * len(paths)
    if len(weights) != len(paths):
        raise DataError(f"{len(weights)} weights for {len(paths)} checkpoints; give one weight per checkpoint")
    if any(w < 0 for w in weights) or sum(weights) <= 0:
        raise DataError(f"weights must be non-negative with a positive sum, got {weights}")
    total = float(sum(weights))
    ckpts = [checkpoint.load(p) for p in paths]
    first = ckpts[0]
    for path, ckpt in zip(paths[1:], ckpts[1:]):
        for key in SHARED:
            if _plain(ckpt[key]) != _plain(first[key]):
                raise DataError(f"{path}: its {key!r} differs from {paths[0]}'s; only runs of one model and graph "
                                "can be averaged")
        if set(ckpt["model"]) != set(first["model"]):
            raise DataError(f"{path}: its weights have other names than {paths[0]}'s")
    buffers = _buffer_names(first["variant"], first["model_args"])
    state = {}
    for name, ref in first["model"].items():
        tensors = [c["model"][name] for c in ckpts]
        for path, t in zip(paths[1:], tensors[1:]):
            if tuple(t.shape) != tuple(ref.shape):
                raise DataError(f"{path}: weight {name} is {tuple(t.shape)}, not {tuple(ref.shape)} as in {paths[0]}")
        if name in buffers or not ref.is_floating_point():
            for path, t in zip(paths[1:], tensors[1:]):
                if not torch.equal(t, ref):
                    raise DataError(f"{path}: its normalizer statistics ({name}) differ from {paths[0]}'s, so the runs "
                                    "did not start from one checkpoint; average only runs warm-started from the same one")
            state[name] = ref.clone()
            continue
        mean = sum(w * t.double() for w, t in zip(weights, tensors)) / total
        state[name] = mean.to(ref.dtype)
    out = {key: first[key] for key in SHARED}
    out["model"] = state
    out["config"] = first.get("config")
    out["spacing"] = first.get("spacing")
    out["step"] = max(int(c.get("step", 0)) for c in ckpts)
    out["averaged_from"] = [str(p) for p in paths]
    out["average_weights"] = [float(w) / total for w in weights]
    return {k: v for k, v in out.items() if v is not None}


def write_average(paths: list[str | Path], out: str | Path, weights: list[float] | None = None) -> Path:
    """:func:`average_checkpoints` written atomically to ``out``."""
    averaged = average_checkpoints(paths, weights)
    checkpoint.save(out, **averaged)
    return Path(out)
