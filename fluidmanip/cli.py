"""The ``fluidmanip`` command line.

Every subcommand reports bad input as one ``error: ...`` line (exit status 2), never a traceback; a
fault of the machine (a full disk, a folder it may not write, memory) is one line with exit status 1,
and so is an unexpected failure, which names its type. ``--debug`` (anywhere on the line) or
``FLUIDMANIP_DEBUG=1`` shows the traceback instead.
"""

from __future__ import annotations

import os

# torch's OpenMP threads otherwise spin and slow everything when both cores are busy.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from fluidmanip.errors import ConfigError, FluidmanipError, NoSpaceError  # noqa: E402
from fluidmanip.files import write_json  # noqa: E402

DEBUG_ENV = "FLUIDMANIP_DEBUG"


def _shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must look like 0/4, got {text!r}") from None
    return i, n


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def _at_least(low: int):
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


def _torch_device(name: str, flag: str = "--device"):
    """The torch device ``name``; a device this machine lacks is a one-line error naming the way out."""
    import torch

    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"{flag} {name!r} is not a device; use cpu or cuda") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(f"{flag} {name}: no CUDA GPU is available on this machine; use {flag} cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ConfigError(f"{flag} {name}: this machine has {torch.cuda.device_count()} CUDA GPU(s)")
    elif device.type != "cpu":
        raise ConfigError(f"{flag} {name!r}: fluidmanip runs on cpu or cuda")
    return device


def _warp_device(name: str) -> str:
    """Check that Warp (the ground truth) can run on ``name`` before any work starts."""
    if name == "cpu":
        return name
    if not name.startswith("cuda"):
        raise ConfigError(f"--device {name!r}: the ground truth runs on cpu or cuda")
    import warp as wp

    from fluidmanip.warp_init import init

    init()
    if not wp.is_cuda_available():
        raise ConfigError(f"--device {name}: no CUDA GPU is available to Warp on this machine; use --device cpu")
    try:
        wp.get_device(name)
    except (RuntimeError, ValueError):
        raise ConfigError(f"--device {name}: Warp has no such device") from None
    return name


def _solver_params(args):
    from dataclasses import replace

    from fluidmanip.typed_config import load_yaml, to_dict
    from fluidmanip.groundtruth.params import PBFParams

    params = load_yaml(PBFParams, args.solver_config) if args.solver_config else PBFParams()
    nan = [k for k, v in to_dict(params).items() if isinstance(v, float) and v != v]
    if nan:
        raise ConfigError(f"{args.solver_config}: {', '.join(nan)} is NaN; give a number")
    if args.spacing is not None:
        try:
            params = replace(params, spacing=args.spacing)
        except ValueError as exc:
            raise ConfigError(f"--spacing {args.spacing}: {exc}") from None
    return params


def cmd_generate(args) -> int:
    from fluidmanip.data.generate import generate

    _warp_device(args.device)
    summary = generate(args.scene, args.episodes, args.seed, args.out, device=args.device, workers=args.workers,
                       shard=args.shard, params=_solver_params(args), frames=args.frames, progress=not args.quiet,
                       force=args.force, max_particles=args.max_particles)
    print(json.dumps(summary))
    if summary.get("merging"):
        print(f"warning: {args.out} was not written: {summary['merging']} holds the merge lock in "
              f"{args.out}.parts; rerun once it is done (if no generate runs, remove {args.out}.parts/.merge-lock)",
              file=sys.stderr)
    if summary.get("speed_clamped"):
        print(f"warning: the ground truth clamped {summary['speed_clamped']} particle speeds to max_speed; "
              "raise max_speed in --solver-config if the scene is meant to move that fast", file=sys.stderr)
    return 0


def cmd_inspect(args) -> int:
    from fluidmanip.data.episodes import validate

    summary, problems = validate(args.file, check_values=not args.fast)
    for k, v in summary.items():
        print(f"{k:16s} {v}")
    if problems:
        for p in problems:
            print(f"problem: {p}", file=sys.stderr)
        print(f"error: {args.file} failed validation ({len(problems)} problem(s))", file=sys.stderr)
        return 1
    print("valid            yes")
    return 0


def cmd_meshes(args) -> int:
    from fluidmanip.geometry.mesh_catalog import CATALOG, get_mesh

    for name, entry in CATALOG.items():
        m = get_mesh(name)
        print(f"{name:12s} {entry.role.value:10s} {len(m.vertices):6d} vertices  {entry.description}")
    return 0


def cmd_scenes(args) -> int:
    from fluidmanip.scenes.families import FAMILIES

    for name, fam in FAMILIES.items():
        print(f"{name:15s} {fam.description}")
    return 0


def cmd_render(args) -> int:
    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.viz.episode import render_episode_file

    with EpisodeFile(args.file) as ef:
        frames = ef.load(args.episode).positions.shape[0]
    bad = [t for t in args.frames or [] if not 0 <= t < frames]
    if bad:
        raise ConfigError(f"--frames {' '.join(map(str, bad))}: episode {args.episode} of {args.file} has frames "
                          f"0 .. {frames - 1}")
    written = render_episode_file(args.file, args.out, episode=args.episode, video=args.video, frames=args.frames,
                                  stride=args.stride)
    for w in written:
        print(w)
    return 0


def cmd_view(args) -> int:
    from fluidmanip.viewer.serve import serve

    serve(args.file, rollout=args.rollout, host=args.host, port=args.port, episode=args.episode, frame=args.frame,
          layout=args.layout, screenshot=args.screenshot, size=args.size)
    return 0


def cmd_export(args) -> int:
    from fluidmanip.interop.export import export

    for path in export(args.file, args.format, args.out, episodes=args.episodes, stride=args.stride, frames=args.frames,
                       predicted=args.predicted, split=args.split, radius=args.radius):
        print(path)
    return 0


def cmd_import(args) -> int:
    from fluidmanip.interop.importer import import_episodes

    if args.out.exists():
        raise FluidmanipError(f"--out {args.out} exists; import writes a new episode file: choose another --out or remove it")

    summary = import_episodes(args.sources, args.scene, args.out, pattern=args.pattern, dt=args.dt, scale=args.scale,
                              up=args.up, spacing=args.spacing, frames=args.frames)
    print(json.dumps(summary))
    return 0


def cmd_demo(args) -> int:
    from fluidmanip.demo import run_demo

    run_demo(Path(args.out), frames=args.frames, seed=args.seed, checkpoint=args.checkpoint, video=not args.no_video)
    return 0


def cmd_train(args) -> int:
    from fluidmanip.typed_config import load_yaml, parse_overrides
    from fluidmanip.training.train_config import TrainConfig

    cfg = load_yaml(TrainConfig, args.config, parse_overrides(args.set))
    _torch_device(cfg.device, "device:")
    if args.nproc_per_node > 1 or args.nnodes > 1:
        # Re-launch this command under torchrun; each process runs the single-process path below.
        from torch.distributed.run import main as torchrun

        if _debug(args):
            os.environ[DEBUG_ENV] = "1"  # the re-launched processes inherit it

        cmd = [f"--nproc-per-node={args.nproc_per_node}", f"--nnodes={args.nnodes}", f"--node-rank={args.node_rank}",
               f"--master-addr={args.master_addr}", f"--master-port={args.master_port}", "-m", "fluidmanip.cli", "train",
               "--config", str(args.config)] + [f"--set={x}" for x in args.set or []] + (["--resume"] if args.resume else []) + \
            ([f"--stop-after={args.stop_after}"] if args.stop_after else [])
        torchrun(cmd)
        return 0
    from fluidmanip.training.train import train

    result = train(cfg, resume=args.resume, progress=not args.quiet, stop_after=args.stop_after)
    if int(os.environ.get("RANK", "0")) == 0:
        print(result.checkpoint)
    return 0


def cmd_rollout(args) -> int:
    from fluidmanip.checkpoint import load, simulator_from_checkpoint
    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.rollout import check_output, rollout_file

    if args.frames is not None and args.frames < HISTORY + 2:
        raise ConfigError(f"--frames {args.frames}: a rollout copies the first {HISTORY + 1} frames and predicts from "
                          f"there, so it needs at least {HISTORY + 2}")
    check_output(args.out, args.data, args.checkpoint)
    device = _torch_device(args.device)
    ckpt = load(args.checkpoint)
    with EpisodeFile(args.data) as ef:
        spacing = float(ef.meta["spacing"])
        lengths = [g["positions"].shape[0] for g in (ef.f["episodes"][n] for n in ef.names) if "positions" in g]
    if args.frames is not None and lengths and args.frames > max(lengths):
        print(f"warning: --frames {args.frames} is longer than every episode of {args.data} ({max(lengths)} frames at "
              "most); each is rolled out to its end", file=sys.stderr)
    trained = ckpt.get("spacing")
    if trained is not None and abs(float(trained) - spacing) > 1e-9 * max(spacing, 1.0):
        raise ConfigError(f"{args.checkpoint} was trained on particles {float(trained) * 1e3:g} mm apart, {args.data} "
                          f"has {spacing * 1e3:g} mm; the model's radii and statistics hold at its training spacing only")
    # Default: the checkpoint's own setting; --project-crossings turns the projection on (at the offset the
    # checkpoint has, else half a spacing), --no-project-crossings off.
    overrides = {}
    baked = float(ckpt["graph"].get("crossing_offset", 0.0) or 0.0)
    if args.project_crossings is True and baked <= 0:
        overrides = {"crossing_offset": 0.5 * float(trained if trained is not None else spacing)}
    elif args.project_crossings is False:
        overrides = {"crossing_offset": 0.0}
    sim, ckpt = simulator_from_checkpoint(args.checkpoint, device, **overrides)
    out = rollout_file(sim, args.data, args.out, checkpoint=str(args.checkpoint), model_name=ckpt["variant"],
                       episodes=args.episodes, frames=args.frames, progress=not args.quiet, stop_nonfinite=True)
    print(out)
    return 0


def cmd_evaluate(args) -> int:
    from fluidmanip.evaluation.evaluate import evaluate_file
    from fluidmanip.experiments.references import reference_results
    from fluidmanip.reports.evaluation_report import markdown, write_report

    if args.suite:
        return _evaluate_suite(args)
    if args.rollouts is None:
        raise FluidmanipError("give a rollout file, or --suite with --models and --checkpoints")
    from fluidmanip.rollout import check_rollout_file

    check_rollout_file(args.rollouts)
    result = evaluate_file(args.rollouts, leaks=not args.no_leaks)
    out = args.out or Path(args.rollouts).parent
    references = reference_results(args.rollouts, out, device=args.device) if result["kind"] == "learned" else {}
    paths = write_report(result, out, Path(args.rollouts).stem, references)
    print(markdown(result, references))
    for p in paths:
        print(p)
    return 0


def _evaluate_suite(args) -> int:
    from fluidmanip.experiments import suite
    from fluidmanip.reports.suite_tables import table1

    models = [m for m in (args.models or "").split(",") if m]
    ckpts = [Path(c) for c in (args.checkpoints or "").split(",") if c]
    if (not models and not args.references_only) or len(models) != len(ckpts):
        raise FluidmanipError(f"--models and --checkpoints must list the same number of entries ({len(models)} vs {len(ckpts)})")
    out = args.out or Path("results") / args.suite
    only = [n for n in (args.sets or "").split(",") if n]
    sets = suite.test_sets(args.suite, args.data_dir, args.episodes, args.seed, args.frames, args.workers, only or None)
    rollouts = suite.run_rollouts(dict(zip(models, ckpts)), sets, out, args.device, args.rollout_frames or args.frames,
                              args.project_crossings, episodes=args.episodes)
    if args.only_rollouts:
        return 0
    summary = suite.summarize(rollouts)
    summary = suite.with_earlier_rows(summary, out) if args.references_only else summary
    written = suite.write_suite_report(summary, rollouts, out, suite=args.suite, videos=args.videos)
    print(table1(summary, list(sets)))
    for w in written:
        print(w)
    return 0


def cmd_benchmark_step(args) -> int:
    from fluidmanip.experiments.timing import benchmark, table

    models = [m for m in args.models.split(",") if m]
    from fluidmanip.models.registry import get_variant

    for m in models:
        get_variant(m)
    result = benchmark(models, args.sizes, args.latent, args.steps, args.device, args.repeats)
    if args.out:
        write_json(args.out, result)
    print(table(result))
    return 0


def cmd_benchmark_radii(args) -> int:
    from fluidmanip.experiments.radii import plot_radius_study, radius_study

    result = radius_study(args.data, episodes=args.episodes)
    write_json(args.out / "radii.json", result)
    plot_radius_study(result, args.out / "radii.png")
    for r, n in zip(result["r_l_spacings"], result["mean_liquid_neighbours"]):
        print(f"r_l = {r:.2f} s: {n:.1f} neighbours")
    return 0


def cmd_control_pour(args) -> int:
    from fluidmanip.control.mpc import MPCSettings
    from fluidmanip.control.pour import run_pour

    if not 0.0 < args.target < 1.0:
        raise FluidmanipError(f"--target is a fraction of the cup's volume in (0, 1), got {args.target}")
    settings = MPCSettings(horizon=args.horizon, replan=args.replan, iterations=args.iterations,
                           predict_outflow=not args.paper_switch, outflow_horizon=args.outflow_horizon,
                           tilt_weight=args.tilt_weight, gain_window=args.gain_window, gain_range=(0.2, args.gain_max),
                           split_switch=not args.no_split_switch, return_rate=args.return_rate, max_rate=args.max_rate)
    report = run_pour(args.checkpoint, args.target, args.out, frames=args.frames, seed=args.seed, settings=settings,
                      video=not args.no_video, closed_loop=args.closed_loop)
    print(json.dumps(report, indent=1))
    return 0


def _named_checkpoints(text: str) -> dict[str, Path]:
    out = {}
    for item in text.split(","):
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise FluidmanipError(f"--checkpoints takes name=path pairs separated by commas, got {item!r}")
        out[name] = Path(path)
    return out


def cmd_experiment(args) -> int:
    from fluidmanip.experiments import manipulation

    ckpts = _named_checkpoints(args.checkpoints)
    if args.which == "two-jugs":
        if len(ckpts) != 1:
            raise FluidmanipError("two-jugs takes one checkpoint, e.g. --checkpoints full=fluidmanip/assets/demo_model.pt")
        result = manipulation.two_jugs(next(iter(ckpts.values())), args.out, frames=args.frames)
        print(json.dumps(result, indent=1))
        return 0
    if args.which == "cement-mixer":
        result = manipulation.cement_mixer(ckpts, args.out, episodes=args.episodes, frames=args.frames,
                                projected=True if args.project_crossings else None)
        print(json.dumps({k: v["mean_rad_s"] for k, v in result.items()}, indent=1))
    else:
        result = manipulation.tunnelling(ckpts, args.out, speeds=args.speeds, episodes=args.episodes, frames=args.frames)
        print(json.dumps(result, indent=1))
    return 0


def cmd_report(args) -> int:
    from fluidmanip.reports.manipulation_page import manipulation_page

    if not args.root.is_dir():
        raise FluidmanipError(f"{args.root} is not a folder; give the folder the manipulation commands wrote into")
    print(manipulation_page(args.root, figure_runs=args.figure_runs))
    return 0


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line (``error: ...``) with a pointer to ``--help``, not the usage block."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see `{self.prog} --help`)\n")


def _add_debug(parser: argparse.ArgumentParser) -> None:
    # SUPPRESS: a subcommand's parser leaves the attribute alone unless --debug is given there.
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help=f"show the traceback of an error (also: {DEBUG_ENV}=1)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fluidmanip", description="Learned liquid dynamics under rigid-body manipulation")
    _add_debug(p)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add_parser = sub.add_parser

    def add_with_debug(*a, **k):
        parser = add_parser(*a, **k)
        _add_debug(parser)
        return parser

    sub.add_parser = add_with_debug

    g = sub.add_parser("generate", help="simulate episodes with the PBF ground truth into an HDF5 file")
    g.add_argument("--scene", required=True, help="scene family (see `fluidmanip scenes`) or a scene YAML file")
    g.add_argument("--episodes", type=_at_least(1), default=1)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--out", required=True, type=Path)
    g.add_argument("--device", default="cpu", help="warp device: cpu or cuda")
    g.add_argument("--workers", type=_at_least(1), default=1, help="episodes simulated in parallel processes")
    g.add_argument("--shard", type=_shard, default=(0, 1), help="i/n: simulate only episodes with index %% n == i")
    g.add_argument("--frames", type=_at_least(1), default=None, help="override the scene's frame count (415)")
    g.add_argument("--spacing", type=_positive, default=None, help="particle lattice spacing in metres (default 0.006)")
    g.add_argument("--force", action="store_true",
                   help="start even when the estimated memory exceeds what this machine has available, "
                        "or the estimated time is more than an hour")
    g.add_argument("--max-particles", type=_at_least(1), default=500_000,
                   help="refuse episodes with more particles than this (default 500000)")
    g.add_argument("--solver-config", type=Path, default=None, help="YAML of PBFParams")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=cmd_generate)

    i = sub.add_parser("inspect", help="summarise and validate an episode file")
    i.add_argument("file", type=Path)
    i.add_argument("--fast", action="store_true", help="skip reading all values (NaN / quaternion checks)")
    i.set_defaults(func=cmd_inspect)

    m = sub.add_parser("meshes", help="list the mesh catalog")
    m.set_defaults(func=cmd_meshes)
    s = sub.add_parser("scenes", help="list the scene families")
    s.set_defaults(func=cmd_scenes)

    r = sub.add_parser("render", help="render an episode of a file to PNG snapshots (and an mp4)")
    r.add_argument("file", type=Path)
    r.add_argument("--out", type=Path, default=Path("render-out"))
    r.add_argument("--episode", type=int, default=0, help="episode position in the file")
    r.add_argument("--video", action="store_true")
    r.add_argument("--frames", type=int, nargs="*", default=None, help="snapshot frames (default: 5 evenly spaced)")
    r.add_argument("--stride", type=_at_least(1), default=2, help="video frame stride")
    r.set_defaults(func=cmd_render)

    vw = sub.add_parser("view", help="interactive 3D viewer in the browser (ground truth, or truth and prediction)")
    vw.add_argument("file", type=Path, help="an episode file, or a rollout file (truth and prediction)")
    vw.add_argument("--rollout", type=Path, default=None, help="a rollout file of FILE's episodes: shows its predictions")
    vw.add_argument("--port", type=int, default=8080)
    vw.add_argument("--host", default="127.0.0.1", help="address to serve on (default: this machine only)")
    vw.add_argument("--episode", type=int, default=0, help="episode position in the file shown first")
    vw.add_argument("--frame", type=int, default=0, help="frame shown first")
    vw.add_argument("--layout", choices=["side-by-side", "overlay"], default="side-by-side",
                    help="with predictions: truth and prediction side by side or in one place")
    vw.add_argument("--screenshot", type=Path, default=None,
                    help="write a PNG of the page from headless Chromium and exit (needs chromium and playwright)")
    vw.add_argument("--size", default="1280x800", help="--screenshot: window size WIDTHxHEIGHT in pixels")
    vw.set_defaults(func=cmd_view)

    ex = sub.add_parser("export", help="write episodes as VTK, PLY, npz or a LagrangeBench / GNS dataset")
    ex.add_argument("file", type=Path, help="an episode or rollout file")
    ex.add_argument("--format", required=True, choices=["vtk", "ply", "npz", "lagrangebench"])
    ex.add_argument("--out", required=True, type=Path, help="output folder")
    ex.add_argument("--episodes", type=int, nargs="*", default=None, help="episode positions (default: all)")
    ex.add_argument("--stride", type=int, default=1, help="write every STRIDE-th frame")
    ex.add_argument("--frames", type=int, default=None, help="only the first FRAMES frames")
    ex.add_argument("--predicted", action="store_true", help="rollout files: export the predictions, not the truth")
    ex.add_argument("--split", default="train", choices=["train", "valid", "test"], help="lagrangebench: the split written")
    ex.add_argument("--radius", type=float, default=None,
                    help="lagrangebench: default_connectivity_radius in metres (default 1.8 spacings)")
    ex.set_defaults(func=cmd_export)

    im = sub.add_parser("import", help="another solver's per-frame particle files (PLY / VTK) into an episode file")
    im.add_argument("sources", type=Path, nargs="+", help="folders of per-frame files, one episode each "
                    "(a SPlisHSPlasH output folder works: its vtk/ subfolder is read)")
    im.add_argument("--scene", required=True, type=Path, help="scene YAML with the objects, their meshes and motions")
    im.add_argument("--out", required=True, type=Path)
    im.add_argument("--pattern", default=None, help="glob picking one series of files, e.g. 'ParticleData_Fluid_*.vtk'")
    im.add_argument("--dt", type=float, default=None, help="seconds between the files' frames (default: the scene's dt)")
    im.add_argument("--scale", type=float, default=1.0, help="multiply positions into metres (0.001 for millimetres)")
    im.add_argument("--up", choices=["z", "y"], default="z", help="the solver's up axis (SPlisHSPlasH: y)")
    im.add_argument("--spacing", type=float, default=None,
                    help="particle spacing in metres (default: median nearest-neighbour distance of frame 0)")
    im.add_argument("--frames", type=int, default=None, help="import only the first FRAMES frames")
    im.set_defaults(func=cmd_import)

    t = sub.add_parser("train", help="train a learned simulator (one process, or several through torchrun)")
    t.add_argument("--config", required=True, type=Path, help="YAML of TrainConfig (fluidmanip/training/train_config.py)")
    t.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="replace a config entry, e.g. --set model=gns --set out=runs/small/gns (repeatable)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--nproc-per-node", type=_at_least(1), default=1, help="processes (GPUs) per node, launched with torchrun")
    t.add_argument("--nnodes", type=_at_least(1), default=1)
    t.add_argument("--node-rank", type=_at_least(0), default=0)
    t.add_argument("--master-addr", default="127.0.0.1")
    t.add_argument("--master-port", type=int, default=29500)
    t.add_argument("--stop-after", type=_at_least(1), default=None, help="end this run after N total steps (resume later)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    ro = sub.add_parser("rollout", help="roll a checkpoint out on the episodes of a file")
    ro.add_argument("--checkpoint", required=True, type=Path)
    ro.add_argument("--data", required=True, type=Path)
    ro.add_argument("--out", required=True, type=Path)
    ro.add_argument("--episodes", type=int, nargs="*", default=None, help="episode positions (default: all)")
    ro.add_argument("--frames", type=int, default=None, help="limit the rollout length (at least 7)")
    ro.add_argument("--device", default="cpu")
    ro.add_argument("--project-crossings", action=argparse.BooleanOptionalAction, default=None,
                    help="undo particles' crossings of object surfaces after every step (against tunnelling); "
                         "default: as the checkpoint was trained")
    ro.add_argument("--quiet", action="store_true")
    ro.set_defaults(func=cmd_rollout)

    ev = sub.add_parser("evaluate", help="Chamfer, MSE and leaks of a rollout file, or a whole suite (JSON, markdown, PNG)")
    ev.add_argument("rollouts", type=Path, nargs="?", default=None)
    ev.add_argument("--out", type=Path, default=None, help="report folder (default: next to the rollout file)")
    ev.add_argument("--no-leaks", action="store_true", help="skip the (slower) leak count")
    ev.add_argument("--suite", default=None, help="run a suite instead (paper): test sets, rollouts, Table 1, figures")
    ev.add_argument("--models", default=None, help="comma-separated model labels, e.g. full,ablated,gns,mgn,mgn_star")
    ev.add_argument("--checkpoints", default=None, help="comma-separated checkpoints, one per model")
    ev.add_argument("--data-dir", type=Path, default=Path("data/suite"), help="where the suite's test sets live")
    ev.add_argument("--episodes", type=_at_least(1), default=10, help="episodes per test set (paper: 120)")
    ev.add_argument("--sets", default=None, help="suite: comma-separated test-set names to run (default: all), e.g. Rotation,Wine-Beaker")
    ev.add_argument("--seed", type=int, default=2, help="test-set seed (training sets use 1)")
    ev.add_argument("--frames", type=_at_least(1), default=None, help="frames per episode (default 415)")
    ev.add_argument("--rollout-frames", type=int, default=None,
                    help="suite: roll out only the first N frames of each test episode (default: all)")
    ev.add_argument("--workers", type=_at_least(1), default=1)
    ev.add_argument("--device", default="cpu")
    ev.add_argument("--videos", action="store_true", help="also write a ground truth | models mp4 of each snapshot set")
    ev.add_argument("--project-crossings", action="store_true",
                    help="suite rollouts with the crossing projection on for every model")
    ev.add_argument("--references-only", action="store_true",
                    help="suite: no models; add the trivial predictors and the chaos floor beside OUT/results.json's learned rows")
    ev.add_argument("--only-rollouts", action="store_true",
                    help="write the missing rollouts and stop (run several at once on disjoint --models, then report)")
    ev.set_defaults(func=cmd_evaluate)

    b = sub.add_parser("benchmark", help="timing benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    bs = bsub.add_parser("step", help="ms per learned step (graph + network) and peak memory vs particle count")
    bs.add_argument("--models", default="full,ablated", help="comma-separated registry names")
    bs.add_argument("--sizes", type=_at_least(1), nargs="*", default=[1000, 2000, 4000, 8000, 16000])
    bs.add_argument("--latent", type=_at_least(1), default=128)
    bs.add_argument("--steps", type=_at_least(1), default=10, help="processor blocks")
    bs.add_argument("--repeats", type=_at_least(1), default=3)
    bs.add_argument("--device", default="cpu")
    bs.add_argument("--out", type=Path, default=None, help="JSON output file")
    bs.set_defaults(func=cmd_benchmark_step)

    br = bsub.add_parser("radii", help="connectivity against r_l and r_ol (the paper's Figure 10)")
    br.add_argument("data", type=Path)
    br.add_argument("--out", type=Path, default=Path("results/radii"))
    br.add_argument("--episodes", type=_at_least(1), default=3)
    br.set_defaults(func=cmd_benchmark_radii)

    c = sub.add_parser("control", help="control through the learned model")
    csub = c.add_subparsers(dest="task", required=True)
    cp = csub.add_parser("pour", help="MPC pouring to a target fill level, replayed in the ground truth")
    cp.add_argument("--target", type=float, required=True, help="fill level, fraction of the cup's volume")
    cp.add_argument("--checkpoint", type=Path, required=True)
    cp.add_argument("--out", type=Path, default=Path("results/pour"))
    cp.add_argument("--frames", type=_at_least(1), default=300)
    cp.add_argument("--horizon", type=_at_least(1), default=30)
    cp.add_argument("--replan", type=_at_least(1), default=5)
    cp.add_argument("--iterations", type=_at_least(1), default=8)
    cp.add_argument("--seed", type=int, default=0)
    cp.add_argument("--outflow-horizon", type=int, default=20,
                    help="frames the predicted return-upright rollout runs on once the jug is upright")
    cp.add_argument("--tilt-weight", type=float, default=0.01, help="stage-1 tilt-progress weight (0: the paper's cost)")
    cp.add_argument("--gain-window", type=int, default=3,
                    help="closed loop: segments pooled for the measured / forecast flow gain (0: all)")
    cp.add_argument("--gain-max", type=float, default=5.0, help="closed loop: upper clip of that gain")
    cp.add_argument("--no-split-switch", action="store_true",
                    help="switch stages only at replanning frames (default: also inside a segment, where the growing forecast reaches the target)")
    cp.add_argument("--max-rate", type=float, default=0.02, help="tilt-rate limit, rad/frame (stage 1; stage 2 too unless --return-rate)")
    cp.add_argument("--return-rate", type=float, default=None, help="stage-2 tilt-rate limit, rad/frame (default: the stage-1 limit)")
    cp.add_argument("--closed-loop", action="store_true",
                    help="apply each plan to the ground truth and replan from its state (default: the paper's open loop)")
    cp.add_argument("--paper-switch", action="store_true", help="switch stages on the measured fill (the paper's rule)")
    cp.add_argument("--no-video", action="store_true")
    cp.set_defaults(func=cmd_control_pour)

    rp = sub.add_parser("report", help="assemble a results page from result files")
    rp.add_argument("which", choices=["manipulation"])
    rp.add_argument("--root", type=Path, default=Path("results/manipulation"))
    rp.add_argument("--figure-runs", default="*", help="glob over ROOT/pour/ run folders drawn in the trajectory figure")
    rp.set_defaults(func=cmd_report)

    x = sub.add_parser("experiment", help="the paper's failure cases measured (cement mixer, tunnelling); two jugs vs each alone")
    x.add_argument("which", choices=["cement-mixer", "tunnelling", "two-jugs"])
    x.add_argument("--project-crossings", action="store_true", help="cement-mixer: roll every model out with the crossing projection")
    x.add_argument("--checkpoints", required=True, help="name=path pairs, e.g. paper=runs/full/checkpoint.pt,ours=runs/sv/checkpoint.pt")
    x.add_argument("--out", type=Path, default=Path("results/experiments"))
    x.add_argument("--episodes", type=_at_least(1), default=2)
    x.add_argument("--frames", type=_at_least(1), default=None)
    x.add_argument("--speeds", type=float, nargs="*", default=[1.0, 2.0, 4.0, 8.0], help="tilt speeds, multiples of training")
    x.set_defaults(func=cmd_experiment)

    d = sub.add_parser("demo", help="a held-out pour: ground truth vs the shipped learned model, to ./demo-out")
    d.add_argument("--out", default="demo-out")
    d.add_argument("--frames", type=_at_least(1), default=240)
    d.add_argument("--seed", type=int, default=7)
    d.add_argument("--checkpoint", type=Path, default=None, help="a model checkpoint (default: the shipped demo model)")
    d.add_argument("--no-video", action="store_true")
    d.set_defaults(func=cmd_demo)
    return p


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def _fault(exc: BaseException) -> str:
    """One line for an exception that is not a user error: what failed and where."""
    if isinstance(exc, OSError):
        from fluidmanip.atomic import is_no_space

        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        if is_no_space(exc):
            return f"no space left on the disk{where}; free some space and rerun (finished outputs are kept)"
        reason = exc.strerror or _one_line(exc) or type(exc).__name__
        return f"{reason}{where}"
    if isinstance(exc, MemoryError):
        return "out of memory; use fewer particles (a larger --spacing), fewer --workers or a smaller batch"
    return (f"unexpected {type(exc).__name__}: {_one_line(exc)[:300]} "
            f"(rerun with --debug or {DEBUG_ENV}=1 for the traceback)")


def _debug(args) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _exit_now(code: int) -> None:
    # HDF5 may crash the process while freeing a file whose write failed (full disk); the message is out
    # and the temporaries are gone, so leave without running the library's finalisers.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if _debug(args):
        return args.func(args)
    try:
        return args.func(args)
    except NoSpaceError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        if argv is None:
            _exit_now(1)
        return 1
    except FluidmanipError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a fault or a bug: one line here, the traceback under --debug
        print(f"error: {_fault(exc)}", file=sys.stderr)
        if argv is None and isinstance(exc, OSError):
            from fluidmanip.atomic import is_no_space

            if is_no_space(exc):
                _exit_now(1)
        return 1


if __name__ == "__main__":
    sys.exit(main())
