"""Every command's options come from one dataclass: `--config FILE.yaml` gives them, flags override the file,
an unknown key is a one-line error, and commands that write outputs save the resolved options beside them."""

import dataclasses
import json
from pathlib import Path

import pytest
import yaml

from fluidmanip import cli
from fluidmanip.cli_args import config_path, resolve
from fluidmanip.demo import DEMO_CHECKPOINT

# Each command with the options it cannot do without, as a --config file would give them.
REQUIRED = {
    ("generate",): {"scene": "rotation", "out": "x.h5"},
    ("inspect",): {"file": "x.h5"},
    ("meshes",): {},
    ("scenes",): {},
    ("render",): {"file": "x.h5"},
    ("view",): {"file": "x.h5"},
    ("export",): {"file": "x.h5", "format": "npz", "out": "o"},
    ("import",): {"sources": ["a", "b"], "scene": "s.yaml", "out": "x.h5"},
    ("rollout",): {"checkpoint": "m.pt", "data": "x.h5", "out": "r.h5"},
    ("evaluate",): {"rollouts": "r.h5"},
    ("benchmark", "step"): {},
    ("benchmark", "radii"): {"data": "x.h5"},
    ("control", "pour"): {"target": 0.3, "checkpoint": "m.pt"},
    ("report",): {"which": "manipulation"},
    ("experiment",): {"which": "tunnelling", "checkpoints": "a=m.pt"},
    ("demo",): {},
    ("average",): {"checkpoints": "a.pt,b.pt", "out": "soup.pt"},
}


def _options(argv):
    args = cli.build_parser().parse_args(argv)
    return resolve(args.command_parser, args.options_class, args)


def _yaml(tmp_path, data, name="options.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_every_command_with_options_is_listed():
    parser = cli.build_parser()
    commands = parser._subparsers._group_actions[0].choices
    names = {words[0] for words in REQUIRED} | {"train"}
    assert set(commands) == names


@pytest.mark.parametrize("words", list(REQUIRED), ids=" ".join)
def test_each_command_takes_its_options_from_config(tmp_path, words):
    options = _options([*words, "--config", str(_yaml(tmp_path, REQUIRED[words]))])
    for key, value in REQUIRED[words].items():
        got = getattr(options, key)
        expected = [Path(v) for v in value] if key == "sources" else value
        assert (got == expected) or (isinstance(got, Path) and got == Path(value)), (key, got)


def test_a_flag_overrides_the_file_and_the_file_overrides_the_default(tmp_path):
    path = _yaml(tmp_path, {"scene": "rotation", "out": "x.h5", "episodes": 3, "seed": 5, "shard": "1/4"})
    options = _options(["generate", "--config", str(path), "--seed", "9", "--scene", "teapot"])
    assert (options.scene, options.seed, options.episodes, options.shard) == ("teapot", 9, 3, (1, 4))
    assert options.workers == 1  # neither says: the dataclass default


def test_a_positional_on_the_line_overrides_the_file(tmp_path):
    options = _options(["inspect", "y.h5", "--config", str(_yaml(tmp_path, {"file": "x.h5", "fast": True}))])
    assert options.file == Path("y.h5") and options.fast is True


def test_values_from_the_file_are_checked_like_flags(tmp_path, capsys):
    path = _yaml(tmp_path, {"scene": "rotation", "out": "x.h5", "episodes": 0})
    assert cli.main(["generate", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "episodes: must be at least 1, got 0" in err


@pytest.mark.parametrize("words", [("meshes",), ("generate",), ("benchmark", "step")], ids=" ".join)
def test_an_unknown_key_is_one_line_with_status_2(tmp_path, capsys, words):
    path = _yaml(tmp_path, {**REQUIRED[words], "episdoes": 3})
    assert cli.main([*words, "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "unknown key(s) episdoes" in err, err


def test_a_required_option_given_nowhere_is_argparse_s_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["generate", "--config", str(_yaml(tmp_path, {"scene": "rotation"}))])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "the following arguments are required: --out" in err


def test_the_saved_config_reads_back_to_the_same_options(tmp_path):
    options = _options(["generate", "--scene", "rotation", "--out", "x.h5", "--shard", "2/3", "--spacing", "0.004"])
    cli.write_resolved(options, tmp_path / "x.h5", "generate", folder=False)
    saved = config_path(tmp_path / "x.h5", "generate", folder=False)
    assert saved == tmp_path / "x.h5.generate-config.yaml"
    assert _options(["generate", "--config", str(saved)]) == options


@pytest.mark.slow  # ~1 min: simulates, rolls out, scores the references and runs the demo
@pytest.mark.skipif(not DEMO_CHECKPOINT.is_file(), reason="the shipped demo model is not built yet")
def test_generate_rollout_evaluate_and_demo_write_their_resolved_config(tmp_path, capsys):
    data, rollouts = tmp_path / "pour.h5", tmp_path / "pour-rollout.h5"
    gen = _yaml(tmp_path, {"scene": "rotation", "out": str(data), "frames": 8, "quiet": True}, "generate.yaml")
    assert cli.main(["generate", "--config", str(gen), "--seed", "3"]) == 0
    saved = yaml.safe_load(config_path(data, "generate", folder=False).read_text())
    assert saved["seed"] == 3 and saved["frames"] == 8 and saved["out"] == str(data)
    assert cli.main(["rollout", "--checkpoint", str(DEMO_CHECKPOINT), "--data", str(data), "--out", str(rollouts),
                     "--quiet"]) == 0
    saved = yaml.safe_load(config_path(rollouts, "rollout", folder=False).read_text())
    assert saved["checkpoint"] == str(DEMO_CHECKPOINT) and saved["project_crossings"] is None
    entry = tmp_path / "pour-entry.h5"
    assert cli.main(["rollout", "--checkpoint", str(DEMO_CHECKPOINT), "--data", str(data), "--out", str(entry),
                     "--wall-entry", "--quiet"]) == 0
    assert yaml.safe_load(config_path(entry, "rollout", folder=False).read_text())["wall_entry"] is True
    gns = DEMO_CHECKPOINT.parents[2] / "results" / "small" / "checkpoints" / "table1" / "gns.pt"
    assert cli.main(["rollout", "--checkpoint", str(gns), "--data", str(data), "--out", str(tmp_path / "g.h5"),
                     "--wall-entry", "--quiet"]) == 2
    assert "trained without signed walls" in capsys.readouterr().err
    assert cli.main(["evaluate", str(rollouts), "--out", str(tmp_path / "report"), "--no-leaks"]) == 0
    saved = yaml.safe_load(config_path(tmp_path / "report" / rollouts.stem, "evaluate", folder=False).read_text())
    assert saved["rollouts"] == str(rollouts) and saved["no_leaks"] is True
    assert json.loads((tmp_path / "report" / f"{rollouts.stem}.json").read_text())["episodes"]
    assert cli.main(["demo", "--out", str(tmp_path / "demo"), "--frames", "10", "--no-video"]) == 0
    saved = yaml.safe_load(config_path(tmp_path / "demo", "demo", folder=True).read_text())
    assert saved == {**{f.name: None for f in dataclasses.fields(cli.opts.DemoOptions)},
                     "out": str(tmp_path / "demo"), "frames": 10, "seed": 7, "no_video": True}
