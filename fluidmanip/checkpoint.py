"""Checkpoints: written atomically by training, loaded with ``weights_only=True`` by everything else.

A checkpoint holds the model weights and normalization statistics, the optimizer, the step, the
random generators' states, the resolved training config, the model variant and graph settings, so
that ``--resume`` continues exactly and a rollout needs nothing else.

:func:`save` refuses weights that are not finite (a diverged run keeps its last good checkpoint) and
a write that cannot fit on the disk; :func:`load` and :func:`model_from_checkpoint` turn a foreign,
corrupt, non-finite or mismatched checkpoint into a :class:`DataError` that names the file.
"""

from __future__ import annotations

import errno
from pathlib import Path

import torch

from fluidmanip.atomic import atomic_file, free_bytes, remove_stale_temporaries, require_space
from fluidmanip.errors import DataError, FluidmanipError, NonFiniteError
from fluidmanip.models.registry import build_model
from fluidmanip.simulator import GraphSettings, LearnedSimulator


def _nonfinite_entries(state: dict) -> list[str]:
    return [k for k, v in state.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not bool(torch.isfinite(v).all())]


def _tensor_bytes(obj) -> int:
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, dict):
        return sum(_tensor_bytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_tensor_bytes(v) for v in obj)
    return 0


def save(path: str | Path, **content) -> None:
    """Write ``content`` to ``path`` atomically; the previous checkpoint stays until the new one is whole.

    Raises :class:`NonFiniteError` (nothing written) when ``content["model"]`` holds NaN or inf, and
    :class:`NoSpaceError` when the disk cannot hold the file. Temporaries of killed writers are removed first.
    """
    path = Path(path)
    bad = _nonfinite_entries(content.get("model", {}))
    if bad:
        raise NonFiniteError(f"training diverged at step {content.get('step', '?')}: the weights hold NaN or inf "
                             f"({', '.join(bad[:3])}{', ...' if len(bad) > 3 else ''}); {path} keeps the last good "
                             "checkpoint: lower lr_init or check the data with `fluidmanip inspect`")
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    # Tensors plus a margin for the pickled config, generator states and the zip container.
    size = int(_tensor_bytes(content) * 1.05) + (1 << 20)
    require_space(path, size, "checkpoint")
    with atomic_file(path) as tmp:
        try:
            torch.save(content, tmp)
        except RuntimeError as exc:
            # torch's zip writer reports a failed write as a RuntimeError with no errno (its text varies):
            # when the room has run out meanwhile, that was the cause.
            if free_bytes(path.parent) < size:
                raise OSError(errno.ENOSPC, f"writing {path} failed ({str(exc).splitlines()[0]})") from exc
            raise


def load(path: str | Path) -> dict:
    """The checkpoint at ``path`` (``weights_only=True``: no pickled code runs) with finite weights."""
    path = Path(path)
    if path.is_dir():
        raise DataError(f"checkpoint {path} is a folder; give the file, e.g. {path / 'checkpoint.pt'}")
    if not path.is_file():
        raise DataError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or foreign files
        raise DataError(f"{path} is not a readable fluidmanip checkpoint ({type(exc).__name__})") from None
    if not isinstance(ckpt, dict):
        raise DataError(f"{path} is not a fluidmanip checkpoint (it holds a {type(ckpt).__name__}, not a mapping)")
    for key in ("model", "variant", "model_args", "graph"):
        if key not in ckpt:
            raise DataError(f"{path} is not a fluidmanip checkpoint (no {key!r} entry)")
    for key, kind in (("model", dict), ("model_args", dict), ("graph", dict), ("variant", str)):
        if not isinstance(ckpt[key], kind):
            raise DataError(f"{path}: the {key!r} entry is a {type(ckpt[key]).__name__}, not a {kind.__name__}")
    bad = _nonfinite_entries(ckpt["model"])
    if bad:
        raise DataError(f"{path} holds non-finite weights (NaN or inf in {', '.join(bad[:3])}"
                        f"{', ...' if len(bad) > 3 else ''}): its training diverged; use an earlier checkpoint")
    return ckpt


def model_from_checkpoint(ckpt: dict, device: str | torch.device = "cpu", path: str | Path = "the checkpoint"):
    """The network of ``ckpt`` in eval mode; a variant, size or weight set that does not fit raises DataError."""
    try:
        model = build_model(ckpt["variant"], **ckpt["model_args"])
    except FluidmanipError as exc:
        raise DataError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise DataError(f"{path}: model_args {ckpt['model_args']} do not fit variant {ckpt['variant']!r} ({exc})") from None
    try:
        model.load_state_dict(ckpt["model"])
    except (RuntimeError, KeyError, TypeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(f"{path}: the weights do not fit variant {ckpt['variant']!r} with model_args "
                        f"{ckpt['model_args']} ({first})") from None
    return model.to(device).eval()


def graph_settings(ckpt: dict, path: str | Path = "the checkpoint", **overrides) -> GraphSettings:
    """The checkpoint's graph settings with ``overrides``; unknown or ill-typed keys raise DataError."""
    try:
        return GraphSettings(**{**ckpt["graph"], **overrides})
    except TypeError as exc:
        raise DataError(f"{path}: its graph settings do not fit this fluidmanip ({exc})") from None


def simulator_from_checkpoint(path: str | Path, device: str | torch.device = "cpu", **overrides) -> tuple[LearnedSimulator, dict]:
    """The learned simulator of a checkpoint; ``overrides`` replace graph settings (e.g. ``crossing_offset``)."""
    ckpt = load(path)
    settings = graph_settings(ckpt, path, **overrides)
    model = model_from_checkpoint(ckpt, device, path)
    return LearnedSimulator(model, settings, device), ckpt

