"""Checkpoints: written atomically by training, loaded with ``weights_only=True`` by everything else.

A checkpoint holds the model weights and normalization statistics, the optimizer, the step, the
random generators' states, the resolved training config, the model variant and graph settings, so
that ``--resume`` continues exactly and a rollout needs nothing else.
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import torch

from fluidmanip.errors import DataError
from fluidmanip.models.registry import build_model
from fluidmanip.simulator import GraphSettings, LearnedSimulator


def save(path: str | Path, **content) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    torch.save(content, tmp)
    os.replace(tmp, path)


def load(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DataError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or foreign files
        raise DataError(f"{path} is not a readable fluidmanip checkpoint ({type(exc).__name__})") from None
    for key in ("model", "variant", "model_args", "graph"):
        if key not in ckpt:
            raise DataError(f"{path} is not a fluidmanip checkpoint (no {key!r} entry)")
    return ckpt


def model_from_checkpoint(ckpt: dict, device: str | torch.device = "cpu"):
    model = build_model(ckpt["variant"], **ckpt["model_args"])
    model.load_state_dict(ckpt["model"])
    return model.to(device).eval()


def simulator_from_checkpoint(path: str | Path, device: str | torch.device = "cpu", **overrides) -> tuple[LearnedSimulator, dict]:
    """The learned simulator of a checkpoint; ``overrides`` replace graph settings (e.g. ``crossing_offset``)."""
    ckpt = load(path)
    model = model_from_checkpoint(ckpt, device)
    return LearnedSimulator(model, GraphSettings(**{**ckpt["graph"], **overrides}), device), ckpt


def graph_dict(settings: GraphSettings) -> dict:
    return asdict(settings)
