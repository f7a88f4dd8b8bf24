"""The options of every ``fluidmanip`` command, one dataclass each: the one place their defaults live.

Each field is a command-line argument (``--max-particles`` for ``max_particles``) and a key of the YAML file
that ``--config`` reads (:mod:`fluidmanip.cli_args`); its help text is the field's ``help``. ``train`` is not
here: its ``--config`` is the typed :class:`fluidmanip.training.train_config.TrainConfig`, and its remaining
flags only launch processes.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from fluidmanip.cli_args import option


def parse_shard(text: str) -> tuple[int, int]:
    """``i/n`` as ``(i, n)``."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must look like 0/4, got {text!r}") from None
    return i, n


def parse_positive(text: str) -> float:
    """A positive finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def at_least(low: int):
    """A parser of integers no smaller than ``low``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


@dataclass(kw_only=True)
class GenerateOptions:
    scene: str = option(help="scene family (see `fluidmanip scenes`) or a scene YAML file")
    episodes: int = option(1, parse=at_least(1))
    seed: int = option(0)
    out: Path = option(help="the episode file written")
    device: str = option("cpu", help="warp device: cpu or cuda")
    workers: int = option(1, parse=at_least(1), help="episodes simulated in parallel processes")
    shard: tuple[int, int] = option((0, 1), parse=parse_shard, text=lambda v: f"{v[0]}/{v[1]}",
                                    help="i/n: simulate only episodes with index % n == i")
    frames: int | None = option(None, parse=at_least(1), help="override the scene's frame count (415)")
    spacing: float | None = option(None, parse=parse_positive, help="particle lattice spacing in metres (default 0.006)")
    force: bool = option(False, help="start even when the estimated memory exceeds what this machine has available, "
                                     "or the estimated time is more than an hour")
    max_particles: int = option(500_000, parse=at_least(1),
                                help="refuse episodes with more particles than this (default 500000)")
    solver_config: Path | None = option(None, help="YAML of PBFParams")
    quiet: bool = option(False, help="no progress bar")


@dataclass(kw_only=True)
class InspectOptions:
    file: Path = option(positional=True, help="the episode file")
    fast: bool = option(False, help="skip reading all values (NaN / quaternion checks)")


@dataclass(kw_only=True)
class NoOptions:
    """A command without options (``meshes``, ``scenes``); its ``--config`` must be empty."""


@dataclass(kw_only=True)
class RenderOptions:
    file: Path = option(positional=True, help="the episode file")
    out: Path = option(Path("render-out"), help="output folder")
    episode: int = option(0, help="episode position in the file")
    video: bool = option(False, help="also write an mp4")
    frames: list[int] | None = option(None, nargs="*", help="snapshot frames (default: 5 evenly spaced)")
    stride: int = option(2, parse=at_least(1), help="video frame stride")


@dataclass(kw_only=True)
class ViewOptions:
    file: Path = option(positional=True, help="an episode file, or a rollout file (truth and prediction)")
    rollout: Path | None = option(None, help="a rollout file of FILE's episodes: shows its predictions")
    port: int = option(8080)
    host: str = option("127.0.0.1", help="address to serve on (default: this machine only)")
    episode: int = option(0, help="episode position in the file shown first")
    frame: int = option(0, help="frame shown first")
    layout: str = option("side-by-side", choices=["side-by-side", "overlay"],
                         help="with predictions: truth and prediction side by side or in one place")
    screenshot: Path | None = option(None, help="write a PNG of the page from headless Chromium and exit "
                                                "(needs chromium and playwright)")
    size: str = option("1280x800", help="--screenshot: window size WIDTHxHEIGHT in pixels")


@dataclass(kw_only=True)
class ExportOptions:
    file: Path = option(positional=True, help="an episode or rollout file")
    format: str = option(choices=["vtk", "ply", "npz", "lagrangebench"])
    out: Path = option(help="output folder")
    episodes: list[int] | None = option(None, nargs="*", help="episode positions (default: all)")
    stride: int = option(1, help="write every STRIDE-th frame")
    frames: int | None = option(None, help="only the first FRAMES frames")
    predicted: bool = option(False, help="rollout files: export the predictions, not the truth")
    split: str = option("train", choices=["train", "valid", "test"], help="lagrangebench: the split written")
    radius: float | None = option(None, help="lagrangebench: default_connectivity_radius in metres (default 1.8 spacings)")


@dataclass(kw_only=True)
class ImportOptions:
    sources: list[Path] = option(positional=True, nargs="+", help="folders of per-frame files, one episode each "
                                 "(a SPlisHSPlasH output folder works: its vtk/ subfolder is read)")
    scene: Path = option(help="scene YAML with the objects, their meshes and motions")
    out: Path = option(help="the episode file written")
    pattern: str | None = option(None, help="glob picking one series of files, e.g. 'ParticleData_Fluid_*.vtk'")
    dt: float | None = option(None, help="seconds between the files' frames (default: the scene's dt)")
    scale: float = option(1.0, help="multiply positions into metres (0.001 for millimetres)")
    up: str = option("z", choices=["z", "y"], help="the solver's up axis (SPlisHSPlasH: y)")
    spacing: float | None = option(None, help="particle spacing in metres (default: median nearest-neighbour distance "
                                              "of frame 0)")
    frames: int | None = option(None, help="import only the first FRAMES frames")


@dataclass(kw_only=True)
class RolloutOptions:
    checkpoint: Path = option(help="the model checkpoint")
    data: Path = option(help="the episode file rolled out on")
    out: Path = option(help="the rollout file written")
    episodes: list[int] | None = option(None, nargs="*", help="episode positions (default: all)")
    frames: int | None = option(None, help="limit the rollout length (at least 7)")
    device: str = option("cpu")
    project_crossings: bool | None = option(None, negatable=True,
                                            help="undo particles' crossings of object surfaces after every step "
                                                 "(against tunnelling); default: as the checkpoint was trained")
    floor_catch: bool | None = option(None, negatable=True,
                                      help="keep an edge from every particle below a floor's top face to the floor, "
                                           "whatever its depth (graph option floor_catch); default: as the checkpoint has it")
    wall_entry: bool | None = option(None, negatable=True,
                                     help="a particle past the middle of a thin wall meets it at the face it entered "
                                          "through (graph option wall_entry; needs signed walls); default: as the "
                                          "checkpoint has it")
    quiet: bool = option(False, help="no progress bar")


@dataclass(kw_only=True)
class EvaluateOptions:
    rollouts: Path | None = option(None, positional=True, help="a rollout file")
    out: Path | None = option(None, help="report folder (default: next to the rollout file)")
    no_leaks: bool = option(False, help="skip the (slower) leak count")
    suite: str | None = option(None, help="run a suite instead (paper): test sets, rollouts, Table 1, figures")
    models: str | None = option(None, help="comma-separated model labels, e.g. full,ablated,gns,mgn,mgn_star")
    checkpoints: str | None = option(None, help="comma-separated checkpoints, one per model")
    data_dir: Path = option(Path("data/suite"), help="where the suite's test sets live")
    episodes: int = option(10, parse=at_least(1), help="episodes per test set (paper: 120)")
    sets: str | None = option(None, help="suite: comma-separated test-set names to run (default: all), "
                                         "e.g. Rotation,Wine-Beaker")
    seed: int = option(2, help="test-set seed (training sets use 1)")
    frames: int | None = option(None, parse=at_least(1), help="frames per episode (default 415)")
    rollout_frames: int | None = option(None, help="suite: roll out only the first N frames of each test episode "
                                                   "(default: all)")
    workers: int = option(1, parse=at_least(1))
    device: str = option("cpu")
    videos: bool = option(False, help="also write a ground truth | models mp4 of each snapshot set")
    project_crossings: bool = option(False, help="suite rollouts with the crossing projection on for every model")
    references_only: bool = option(False, help="suite: no models; add the trivial predictors and the chaos floor "
                                               "beside OUT/results.json's learned rows")
    only_rollouts: bool = option(False, help="write the missing rollouts and their table rows "
                                             "(rollouts/*.row.json) and stop (run several at once on disjoint "
                                             "--models, then report)")
    references_dir: Path | None = option(None, help="suite: where the references' rollouts are kept (default "
                                                    "OUT/rollouts); name one folder for a raw and a projected suite")
    pair: str = option("full,gns", help="suite: two model labels whose per-episode paired differences "
                                        "(bootstrap intervals) are reported, a,b (the report skips it without both)")


@dataclass(kw_only=True)
class BenchmarkStepOptions:
    models: str = option("full,ablated", help="comma-separated registry names")
    sizes: list[int] = option([1000, 2000, 4000, 8000, 16000], parse=at_least(1), nargs="*", help="particle counts")
    latent: int = option(128, parse=at_least(1))
    steps: int = option(10, parse=at_least(1), help="processor blocks")
    repeats: int = option(3, parse=at_least(1))
    device: str = option("cpu")
    out: Path | None = option(None, help="JSON output file")


@dataclass(kw_only=True)
class BenchmarkRadiiOptions:
    data: Path = option(positional=True, help="an episode file")
    out: Path = option(Path("results/radii"), help="output folder")
    episodes: int = option(3, parse=at_least(1))


@dataclass(kw_only=True)
class AverageOptions:
    checkpoints: str = option(positional=True, help="comma-separated checkpoints warm-started from one checkpoint "
                                                    "(same model, graph and normalizers)")
    out: Path = option(help="the averaged checkpoint written")
    weights: str | None = option(None, help="comma-separated weights, one per checkpoint (default: uniform)")


@dataclass(kw_only=True)
class ControlPourOptions:
    target: float = option(help="fill level, fraction of the cup's volume")
    checkpoint: Path = option(help="the model checkpoint")
    out: Path = option(Path("results/pour"), help="output folder")
    frames: int = option(300, parse=at_least(1))
    horizon: int = option(30, parse=at_least(1))
    replan: int = option(5, parse=at_least(1))
    iterations: int = option(8, parse=at_least(1))
    seed: int = option(0)
    outflow_horizon: int = option(20, help="frames the predicted return-upright rollout runs on once the jug is upright")
    tilt_weight: float = option(0.01, help="stage-1 tilt-progress weight (0: the paper's cost)")
    gain_window: int = option(3, help="closed loop: segments pooled for the measured / forecast flow gain (0: all)")
    gain_max: float = option(5.0, help="closed loop: upper clip of that gain")
    no_split_switch: bool = option(False, help="switch stages only at replanning frames (default: also inside a "
                                               "segment, where the growing forecast reaches the target)")
    max_rate: float = option(0.02, help="tilt-rate limit, rad/frame (stage 1; stage 2 too unless --return-rate)")
    return_rate: float | None = option(None, help="stage-2 tilt-rate limit, rad/frame (default: the stage-1 limit)")
    closed_loop: bool = option(False, help="apply each plan to the ground truth and replan from its state "
                                           "(default: the paper's open loop)")
    paper_switch: bool = option(False, help="switch stages on the measured fill (the paper's rule)")
    project_crossings: bool = option(False, help="plan with the learned model's crossing projection on (default: "
                                                 "as the checkpoint has it)")
    no_video: bool = option(False, help="no mp4")


@dataclass(kw_only=True)
class ReportOptions:
    which: str = option(positional=True, choices=["manipulation"], help="the page")
    root: Path = option(Path("results/manipulation"), help="the folder the results were written into")
    figure_runs: str = option("*", help="glob over ROOT/pour/ run folders drawn in the trajectory figure")


@dataclass(kw_only=True)
class ExperimentOptions:
    which: str = option(positional=True, choices=["cement-mixer", "tunnelling", "two-jugs"], help="the experiment")
    project_crossings: bool = option(False, help="cement-mixer: roll every model out with the crossing projection")
    checkpoints: str = option(help="name=path pairs, e.g. paper=runs/full/checkpoint.pt,ours=runs/sv/checkpoint.pt")
    out: Path = option(Path("results/experiments"), help="output folder")
    episodes: int = option(2, parse=at_least(1))
    frames: int | None = option(None, parse=at_least(1))
    speeds: list[float] = option([1.0, 2.0, 4.0, 8.0], nargs="*", help="tilt speeds, multiples of training")


@dataclass(kw_only=True)
class DemoOptions:
    out: Path = option(Path("demo-out"), help="output folder")
    frames: int = option(240, parse=at_least(1))
    seed: int = option(7)
    checkpoint: Path | None = option(None, help="a model checkpoint (default: the shipped demo model)")
    no_video: bool = option(False, help="no mp4")
