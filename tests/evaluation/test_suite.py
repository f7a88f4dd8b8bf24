"""The suite command end to end on two tiny models and short test sets."""

import json

import pytest

from fluidmanip.reports.suite_tables import table1
from fluidmanip.training.train_config import TrainConfig
from fluidmanip.training.train import train


def test_table_marks_the_best_per_row():
    summary = {"a": {"S": {"chamfer_mm_mean": 2.0, "chamfer_mm_std": 0.1, "particles": 10}},
               "b": {"S": {"chamfer_mm_mean": 1.0, "chamfer_mm_std": 0.2, "particles": 10}}}
    row = table1(summary, ["S"]).splitlines()[-1]
    assert row == "| S | 10 | 2.00 ± 0.10 | **1.00 ± 0.20** |"


@pytest.mark.slow
def test_suite_command(tiny_dataset, tmp_path, monkeypatch):
    ckpts = []
    for model in ("full", "gns"):
        cfg = TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / model), model=model, latent=8, processor_steps=1,
                          steps=2, stats_samples=2, valid_every=0)
        ckpts.append(str(train(cfg, progress=False).checkpoint))
    from fluidmanip.experiments import suite

    monkeypatch.setitem(suite.SUITES, "mini", {"Rotation": "rotation", "Wine-Beaker": "wine_beaker"})
    monkeypatch.setitem(suite.SNAPSHOT_SETS, "mini", ("Wine-Beaker",))
    monkeypatch.setattr(suite, "TABLE3_OBJECTS", ("martini",))
    real_report = suite.write_suite_report
    monkeypatch.setattr(suite, "write_suite_report",
                        lambda summary, rollouts, out, **kw: real_report(summary, rollouts, out, ("martini",), **kw))
    from fluidmanip import cli

    code = cli.main(["evaluate", "--suite", "mini", "--models", "full,gns", "--checkpoints", ",".join(ckpts),
                     "--data-dir", str(tmp_path / "data"), "--episodes", "1", "--frames", "10", "--out", str(tmp_path / "res"), "--only-rollouts"])
    assert code == 0 and not (tmp_path / "res" / "results.json").exists()
    # 2 models and the 4 references (static, carried, ballistic, chaos floor) on 2 sets.
    assert len(list((tmp_path / "res" / "rollouts").glob("*.h5"))) == 12
    assert len(list((tmp_path / "res" / "rollouts").glob("*.row.json"))) == 12  # the rows, kept to commit
    code = cli.main(["evaluate", "--suite", "mini", "--models", "full,gns", "--checkpoints", ",".join(ckpts),
                     "--data-dir", str(tmp_path / "data"), "--episodes", "1", "--frames", "10", "--out", str(tmp_path / "res"),
                     "--videos"])
    assert code == 0
    res = json.loads((tmp_path / "res" / "results.json").read_text())
    assert set(res) == {"full", "gns", "static", "carried", "ballistic", "chaos_floor"}
    assert set(res["full"]) == {"Rotation", "Wine-Beaker"}
    assert res["full"]["Rotation"]["kind"] == "learned" and res["static"]["Rotation"]["kind"] == "trivial"
    assert res["chaos_floor"]["Rotation"]["kind"] == "floor"
    assert len(res["full"]["Rotation"]["chamfer_mm_episodes"]) == len(res["full"]["Rotation"]["curves_episodes"]) == 1
    row = res["full"]["Rotation"]
    assert 0.0 <= row["crossed_fraction_mean"] <= 1.0 and len(row["crossed_episodes"]) == 1
    assert row["crossed_fraction_ground_truth"] == 0.0  # the solver's particles never pass through a wall
    assert "| crossed a wall (truth) |" in (tmp_path / "res" / "physics.md").read_text()
    paired_md = (tmp_path / "res" / "paired.md").read_text()  # full - gns per episode, both sets
    assert "| full − gns mm | 95 % interval |" in paired_md and "| Rotation | 1 |" in paired_md
    assert "| **all sets** (pooled) | 2 |" in paired_md and (tmp_path / "res" / "paired_curves.png").exists()
    table = (tmp_path / "res" / "table1.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| Rotation") or line.startswith("| Wine-Beaker")]
    assert [row.count("**") for row in rows] == [2, 2]  # one best learned cell per row
    assert "| full | gns | static (trivial) | carried (trivial) | ballistic (trivial) | chaos_floor (floor) |" in table
    assert "Chaos floor (the ground truth against itself" in table and "different ground truths" not in table
    # References alone, added beside the learned rows already in results.json.
    assert cli.main(["evaluate", "--suite", "mini", "--references-only", "--data-dir", str(tmp_path / "data"), "--episodes", "1",
                     "--frames", "10", "--out", str(tmp_path / "res")]) == 0
    again = json.loads((tmp_path / "res" / "results.json").read_text())
    assert list(again) == list(res) and again["full"] == res["full"]
    assert (tmp_path / "res" / "figure9_chamfer_curves.png").stat().st_size > 5000
    assert (tmp_path / "res" / "snapshots_wine_beaker.png").exists()
    assert (tmp_path / "res" / "video_wine_beaker.mp4").stat().st_size > 1000
    t3 = (tmp_path / "res" / "table3_graph_sizes.md").read_text().splitlines()[-1].split("|")
    ours, base = int(t3[2]), int(t3[4])
    assert 2.0 <= base / ours <= 5.0


@pytest.mark.slow
def test_suite_rollouts_with_projection(tiny_dataset, tmp_path):
    """--project-crossings gives every model the same post-step correction (a rollout file per model)."""
    from fluidmanip.checkpoint import load
    from fluidmanip.experiments.suite import run_rollouts

    cfg = TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / "m"), latent=8, processor_steps=1, steps=2,
                      stats_samples=2, valid_every=0)
    ck = train(cfg, progress=False).checkpoint
    assert load(ck)["graph"]["crossing_offset"] == 0.0
    paths = run_rollouts({"m": ck}, {"S": tiny_dataset}, tmp_path / "res", frames=10, project_crossings=True, episodes=1,
                         references_dir=tmp_path / "refs")
    assert paths[("carried", "S")] == tmp_path / "refs" / "carried-S.h5" and paths[("carried", "S")].exists()
    assert not list((tmp_path / "res" / "rollouts").glob("carried-*"))  # shared with a raw suite, not copied
    import h5py

    with h5py.File(paths[("m", "S")], "r") as f:
        assert len(f["episodes"]) == 1  # only the first episode
        ep = f["episodes"][sorted(f["episodes"])[0]]
        assert "predicted" in ep and len(ep["predicted"]) == 10  # only the first frames


@pytest.mark.slow
def test_suite_sets_can_be_chosen(tmp_path):
    from fluidmanip.errors import ConfigError
    from fluidmanip.experiments.suite import test_sets

    with pytest.raises(ConfigError, match="unknown test set 'Rotatio'"):
        test_sets("paper", tmp_path, 1, 2, 8, only=["Rotatio"])
    sets = test_sets("paper", tmp_path, 1, 2, 8, only=["Rotation"])
    assert list(sets) == ["Rotation"] and sets["Rotation"].exists()


def test_table_names_a_learned_value_that_loses_to_a_trivial_one():
    row = {"chamfer_mm_std": 0.0, "particles": 10}
    summary = {"full": {"S": {**row, "chamfer_mm_mean": 8.3, "kind": "learned"}},
               "static": {"S": {**row, "chamfer_mm_mean": 1.9, "kind": "trivial"}},
               "chaos_floor": {"S": {**row, "chamfer_mm_mean": 1.0, "kind": "floor"}}}
    table = table1(summary, ["S"])
    assert "| S | 10 | **8.30 ± 0.00** | 1.90 ± 0.00 | 1.00 ± 0.00 |" in table
    assert "- S: full 8.3 mm is worse than the trivial static 1.9 mm." in table


def test_rows_from_different_ground_truths_are_named():
    from fluidmanip.experiments.suite import with_earlier_rows
    from fluidmanip.reports.suite_tables import ground_truth_note, physics_table

    row = {"chamfer_mm_std": 0.0, "particles": 10, "chamfer_mm_mean": 1.0}
    now = {"static": {"S": {**row, "kind": "trivial", "solver": {"friction": 0.5, "substeps": 4}}}}
    assert ground_truth_note(now) == []
    merged = {"full": {"S": row}, **now}  # a row written before the solver settings were recorded
    note = " ".join(ground_truth_note(merged))
    assert "full: test sets whose solver settings the results do not record" in note and "static: " in note
    assert "friction 0.5" in note and "Rows from different ground truths" in table1(merged, ["S"])
    assert "| full | S | 1.0 | nan % | nan % (nan %) | nan | nan % |" in physics_table(merged, ["S"])  # measures it predates
    merged["full"]["S"] = {**row, "crossed_fraction_mean": 0.125, "crossed_fraction_ground_truth": 0.0}
    assert "| full | S | 1.0 | nan % | 12.5 % (0.0 %) | nan | nan % |" in physics_table(merged, ["S"])


def test_summary_averages_the_tunnelling_share_over_episodes(monkeypatch, tmp_path):
    from fluidmanip.experiments import suite

    eps = [{"chamfer_mm": c, "chamfer_curve_mm": [c] * 8, "particles": 10, "leak_fraction_predicted": 0.0,
            "crossed_fraction_predicted": x, "crossed_fraction_ground_truth": 0.0, "poured_gap": 0.1, "density_gap": 0.2}
           for c, x in ((1.0, 0.25), (3.0, 0.05))]
    monkeypatch.setattr(suite, "evaluate_file", lambda path, leaks: {
        "kind": "learned", "solver": None, "chamfer_mm_mean": 2.0, "chamfer_mm_std": 1.0, "ms_per_step_mean": 1.0,
        "episodes": eps})
    (tmp_path / "r.h5").write_bytes(b"")
    row = suite.summarize({("full", "S"): tmp_path / "r.h5"})["full"]["S"]
    assert row["crossed_episodes"] == [0.25, 0.05] and row["crossed_fraction_mean"] == pytest.approx(0.15)
    assert row["crossed_fraction_ground_truth"] == 0.0


def test_a_kept_row_stands_for_a_rollout_file_that_is_gone(monkeypatch, tmp_path):
    """A suite longer than a machine keeps its files goes on from the rows committed beside the rollouts."""
    import os

    from fluidmanip.errors import ConfigError
    from fluidmanip.experiments import suite

    calls = []

    def fake_evaluate(path, leaks):
        calls.append(path)
        c = float(len(calls))  # a new value on every evaluation
        ep = {"chamfer_mm": c, "chamfer_curve_mm": [c] * 8, "particles": 10, "leak_fraction_predicted": 0.0,
              "crossed_fraction_predicted": 0.1, "crossed_fraction_ground_truth": 0.0, "poured_gap": 0.1,
              "density_gap": 0.2}
        return {"kind": "learned", "solver": None, "chamfer_mm_mean": c, "chamfer_mm_std": 0.0,
                "ms_per_step_mean": 1.0, "episodes": [ep, ep]}

    monkeypatch.setattr(suite, "evaluate_file", fake_evaluate)
    rollout = tmp_path / "rollouts" / "full-S.h5"
    rollout.parent.mkdir()
    rollout.write_bytes(b"")
    key = ("full", "S")
    first = suite.summarize({key: rollout})["full"]["S"]
    kept = tmp_path / "rollouts" / "full-S.row.json"
    assert suite.row_path(rollout) == kept and json.loads(kept.read_text()) == first
    assert suite.has_row(rollout) and suite.has_row(rollout, 2) and not suite.has_row(rollout, 6)
    assert suite.summarize({key: rollout})["full"]["S"] == first and len(calls) == 1  # the row, not the file
    rollout.unlink()
    assert suite.summarize({key: rollout})["full"]["S"] == first and len(calls) == 1
    rollout.write_bytes(b"")  # rolled out again after its row: evaluated again
    t = kept.stat().st_mtime
    os.utime(rollout, (t + 10, t + 10))
    assert suite.summarize({key: rollout})["full"]["S"]["chamfer_mm_mean"] == 2.0 and len(calls) == 2
    with pytest.raises(ConfigError, match="no rollout file .*other-S.h5 and no kept row"):
        suite.summarize({("other", "S"): tmp_path / "rollouts" / "other-S.h5"})


@pytest.mark.slow
def test_suite_rolls_out_only_what_has_no_kept_row(tiny_dataset, tmp_path):
    from fluidmanip.experiments.suite import run_rollouts, summarize

    cfg = TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / "m"), latent=8, processor_steps=1, steps=2,
                      stats_samples=2, valid_every=0)
    ck = train(cfg, progress=False).checkpoint
    kw = dict(frames=8, episodes=1, references_dir=tmp_path / "refs")
    paths = run_rollouts({"m": ck}, {"S": tiny_dataset}, tmp_path / "res", **kw)
    rows = summarize(paths)
    for p in paths.values():
        p.unlink()  # a fresh machine: the rows were committed, the rollout files were not
    again = run_rollouts({"m": ck}, {"S": tiny_dataset}, tmp_path / "res", **kw)
    assert again == paths and not any(p.exists() for p in again.values())
    assert json.dumps(summarize(again), sort_keys=True) == json.dumps(rows, sort_keys=True)  # as results.json has it
    run_rollouts({"m": ck}, {"S": tiny_dataset}, tmp_path / "res", **{**kw, "episodes": 2})  # a row of 1 episode
    assert paths[("m", "S")].exists() and paths[("carried", "S")].exists()
