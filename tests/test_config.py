import pytest

from fluidmanip.typed_config import dump_yaml, from_dict, load_yaml
from fluidmanip.errors import ConfigError
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.scenes.scene_config import SceneConfig


def test_round_trip_and_unknown_keys(tmp_path):
    p = PBFParams(substeps=8, gravity=(0.0, 0.0, -1.0))
    path = tmp_path / "p.yaml"
    path.write_text(dump_yaml(p))
    assert load_yaml(PBFParams, path) == p
    with pytest.raises(ConfigError, match="unknown key.*substep"):
        from_dict(PBFParams, {"substep": 3})
    with pytest.raises(ConfigError, match="expected an integer"):
        from_dict(PBFParams, {"substeps": "many"})
    with pytest.raises(ConfigError, match="friction is a wall drag rate"):
        from_dict(PBFParams, {"friction": -3.0})
    assert from_dict(PBFParams, {"friction": float("inf")}).drag_keep(0.01) == 0.0


def test_nested_scene_config_and_missing_keys():
    cfg = from_dict(SceneConfig, {"name": "s", "objects": [{"name": "a", "mesh": "vase", "position": [0, 0, 1]}],
                                  "liquid": [{"container": "a", "particles": 10}]})
    assert cfg.objects[0].position == (0.0, 0.0, 1.0) and cfg.liquid[0].particles == 10
    with pytest.raises(ConfigError, match=r"objects\[0\]: missing required key\(s\) mesh"):
        from_dict(SceneConfig, {"name": "s", "objects": [{"name": "a"}], "liquid": []})
    with pytest.raises(ConfigError, match="does not exist"):
        load_yaml(SceneConfig, "/nonexistent.yaml")


def test_shipped_training_configs_parse():
    from pathlib import Path

    from fluidmanip.training.train_config import TrainConfig

    root = Path(__file__).resolve().parents[1] / "configs"
    paths = sorted(root.glob("*.yaml")) + sorted((root / "recipe").glob("*.yaml"))  # the recipe's ablation rows too
    assert len(paths) > 20
    for path in paths:
        cfg = load_yaml(TrainConfig, path)
        assert cfg.train and cfg.steps > 0, path


def test_command_line_overrides():
    from fluidmanip.typed_config import parse_overrides
    from fluidmanip.training.train_config import TrainConfig

    over = parse_overrides(["model=gns", "out=runs/small/gns", "steps=10", "lr_init=1e-3"])
    cfg = load_yaml(TrainConfig, "configs/small.yaml", over)
    assert (cfg.model, cfg.out, cfg.steps, cfg.latent) == ("gns", "runs/small/gns", 10, 48)
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_overrides(["model"])
    with pytest.raises(ConfigError, match="unknown key.*modle"):
        load_yaml(TrainConfig, "configs/small.yaml", parse_overrides(["modle=gns"]))
