"""The ``fluidmanip`` command line.

Every subcommand reports bad input as one ``error: ...`` line (exit status 2), never a traceback; a
fault of the machine (a full disk, a folder it may not write, memory) is one line with exit status 1,
and so is an unexpected failure, which names its type. ``--debug`` (anywhere on the line) or
``FLUIDMANIP_DEBUG=1`` shows the traceback instead.

The arguments of every subcommand but ``train`` are generated from its options dataclass
(:mod:`fluidmanip.command_options`, through :mod:`fluidmanip.cli_args`): each takes ``--config FILE.yaml``,
flags override the file, and a command that writes outputs saves the resolved options beside them.
"""

from __future__ import annotations

import os

# torch's OpenMP threads otherwise spin and slow everything when both cores are busy.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from fluidmanip import command_options as opts  # noqa: E402
from fluidmanip.cli_args import add_arguments, resolve, write_resolved  # noqa: E402
from fluidmanip.errors import ConfigError, FluidmanipError, NoSpaceError  # noqa: E402
from fluidmanip.files import write_json  # noqa: E402

DEBUG_ENV = "FLUIDMANIP_DEBUG"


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
    write_resolved(args.options, args.out, "generate", folder=False)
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
    write_resolved(args.options, args.out, "render", folder=True)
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
    write_resolved(args.options, args.out, "export", folder=True)
    return 0


def cmd_import(args) -> int:
    from fluidmanip.interop.importer import import_episodes

    if args.out.exists():
        raise FluidmanipError(f"--out {args.out} exists; import writes a new episode file: choose another --out or remove it")

    summary = import_episodes(args.sources, args.scene, args.out, pattern=args.pattern, dt=args.dt, scale=args.scale,
                              up=args.up, spacing=args.spacing, frames=args.frames)
    write_resolved(args.options, args.out, "import", folder=False)
    print(json.dumps(summary))
    return 0


def cmd_demo(args) -> int:
    from fluidmanip.demo import run_demo

    run_demo(Path(args.out), frames=args.frames, seed=args.seed, checkpoint=args.checkpoint, video=not args.no_video)
    write_resolved(args.options, args.out, "demo", folder=True)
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
        if result.best is not None:
            print(f"best screen: step {result.best['step']}, {result.best['chamfer_mm']:.1f} mm "
                  f"({result.checkpoint.parent / 'best.pt'})", file=sys.stderr)
    return 0


def cmd_average(args) -> int:
    from fluidmanip.training.average import write_average

    paths = [Path(p) for p in args.checkpoints.split(",") if p]
    weights = None
    if args.weights:
        try:
            weights = [float(w) for w in args.weights.split(",")]
        except ValueError:
            raise ConfigError(f"--weights must be comma-separated numbers, got {args.weights!r}") from None
    out = write_average(paths, args.out, weights)
    print(out)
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
    # checkpoint has, else projection.default_offset), --no-project-crossings off.
    overrides = {}
    baked = float(ckpt["graph"].get("crossing_offset", 0.0) or 0.0)
    if args.project_crossings is True and baked <= 0:
        from fluidmanip.projection import default_offset

        overrides = {"crossing_offset": default_offset(trained if trained is not None else spacing)}
    elif args.project_crossings is False:
        overrides = {"crossing_offset": 0.0}
    if args.floor_catch is not None:
        overrides["floor_catch"] = args.floor_catch
    if args.wall_entry is not None:
        if args.wall_entry and not ckpt["graph"].get("signed_walls"):
            raise ConfigError(f"--wall-entry moves the signed walls' points, and {args.checkpoint} was trained without "
                              "signed walls; drop --wall-entry")
        overrides["wall_entry"] = args.wall_entry
    sim, ckpt = simulator_from_checkpoint(args.checkpoint, device, **overrides)
    out = rollout_file(sim, args.data, args.out, checkpoint=str(args.checkpoint), model_name=ckpt["variant"],
                       episodes=args.episodes, frames=args.frames, progress=not args.quiet, stop_nonfinite=True)
    write_resolved(args.options, args.out, "rollout", folder=False)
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
    write_resolved(args.options, Path(out) / Path(args.rollouts).stem, "evaluate", folder=False)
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
    pair = tuple(p.strip() for p in args.pair.split(","))
    if len(pair) != 2 or not all(pair):
        raise FluidmanipError(f"--pair names two model labels, a,b (e.g. full,gns); got {args.pair!r}")
    rollouts = suite.run_rollouts(dict(zip(models, ckpts)), sets, out, args.device, args.rollout_frames or args.frames,
                                  args.project_crossings, episodes=args.episodes, references_dir=args.references_dir)
    summary = suite.summarize(rollouts)  # keeps every row beside its rollout file
    if args.only_rollouts:
        return 0
    summary = suite.with_earlier_rows(summary, out) if args.references_only else summary
    written = suite.write_suite_report(summary, rollouts, out, suite=args.suite, videos=args.videos, pair=pair)
    write_resolved(args.options, out, "evaluate", folder=True)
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
        write_resolved(args.options, args.out, "benchmark-step", folder=False)
    print(table(result))
    return 0


def cmd_benchmark_radii(args) -> int:
    from fluidmanip.experiments.radii import plot_radius_study, radius_study

    result = radius_study(args.data, episodes=args.episodes)
    write_json(args.out / "radii.json", result)
    plot_radius_study(result, args.out / "radii.png")
    write_resolved(args.options, args.out, "benchmark-radii", folder=True)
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
                      video=not args.no_video, closed_loop=args.closed_loop, project_crossings=args.project_crossings)
    write_resolved(args.options, args.out, "control-pour", folder=True)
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
    result = _run_experiment(manipulation, ckpts, args)
    write_resolved(args.options, args.out, f"experiment-{args.which}", folder=True)
    return result


def _run_experiment(manipulation, ckpts: dict[str, Path], args) -> int:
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
    write_resolved(args.options, args.root, "report", folder=True)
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

    def command(parent, name: str, options: type, func, **kw):
        """A subcommand whose arguments are the fields of ``options`` (plus ``--config``)."""
        parser = parent.add_parser(name, **kw)
        add_arguments(parser, options)
        parser.set_defaults(func=func, options_class=options, command_parser=parser)
        return parser

    command(sub, "generate", opts.GenerateOptions, cmd_generate,
            help="simulate episodes with the PBF ground truth into an HDF5 file")
    command(sub, "inspect", opts.InspectOptions, cmd_inspect, help="summarise and validate an episode file")
    command(sub, "meshes", opts.NoOptions, cmd_meshes, help="list the mesh catalog")
    command(sub, "scenes", opts.NoOptions, cmd_scenes, help="list the scene families")
    command(sub, "render", opts.RenderOptions, cmd_render,
            help="render an episode of a file to PNG snapshots (and an mp4)")
    command(sub, "view", opts.ViewOptions, cmd_view,
            help="interactive 3D viewer in the browser (ground truth, or truth and prediction)")
    command(sub, "export", opts.ExportOptions, cmd_export,
            help="write episodes as VTK, PLY, npz or a LagrangeBench / GNS dataset")
    command(sub, "import", opts.ImportOptions, cmd_import,
            help="another solver's per-frame particle files (PLY / VTK) into an episode file")

    t = sub.add_parser("train", help="train a learned simulator (one process, or several through torchrun)")
    t.add_argument("--config", required=True, type=Path, help="YAML of TrainConfig (fluidmanip/training/train_config.py)")
    t.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="replace a config entry, e.g. --set model=gns --set out=runs/small/gns (repeatable)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--nproc-per-node", type=opts.at_least(1), default=1, help="processes (GPUs) per node, launched with torchrun")
    t.add_argument("--nnodes", type=opts.at_least(1), default=1)
    t.add_argument("--node-rank", type=opts.at_least(0), default=0)
    t.add_argument("--master-addr", default="127.0.0.1")
    t.add_argument("--master-port", type=int, default=29500)
    t.add_argument("--stop-after", type=opts.at_least(1), default=None, help="end this run after N total steps (resume later)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    command(sub, "average", opts.AverageOptions, cmd_average,
            help="average the weights of checkpoints trained from one start (a model soup)")
    command(sub, "rollout", opts.RolloutOptions, cmd_rollout, help="roll a checkpoint out on the episodes of a file")
    command(sub, "evaluate", opts.EvaluateOptions, cmd_evaluate,
            help="Chamfer, MSE and leaks of a rollout file, or a whole suite (JSON, markdown, PNG)")

    b = sub.add_parser("benchmark", help="timing benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    command(bsub, "step", opts.BenchmarkStepOptions, cmd_benchmark_step,
            help="ms per learned step (graph + network) and peak memory vs particle count")
    command(bsub, "radii", opts.BenchmarkRadiiOptions, cmd_benchmark_radii,
            help="connectivity against r_l and r_ol (the paper's Figure 10)")

    c = sub.add_parser("control", help="control through the learned model")
    csub = c.add_subparsers(dest="task", required=True)
    command(csub, "pour", opts.ControlPourOptions, cmd_control_pour,
            help="MPC pouring to a target fill level, replayed in the ground truth")

    command(sub, "report", opts.ReportOptions, cmd_report, help="assemble a results page from result files")
    command(sub, "experiment", opts.ExperimentOptions, cmd_experiment,
            help="the paper's failure cases measured (cement mixer, tunnelling); two jugs vs each alone")
    command(sub, "demo", opts.DemoOptions, cmd_demo,
            help="a held-out pour: ground truth vs the shipped learned model, to ./demo-out")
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


def _run(args) -> int:
    """Resolve the command's options (defaults, ``--config``, flags) onto ``args``, then run it."""
    if getattr(args, "options_class", None) is not None:
        args.options = resolve(args.command_parser, args.options_class, args)
    return args.func(args)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if _debug(args):
        return _run(args)
    try:
        return _run(args)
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
