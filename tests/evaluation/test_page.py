"""The manipulation page from hand-written result files."""

import json

import numpy as np

from fluidmanip import cli


def test_page_collects_every_part(tmp_path):
    root = tmp_path / "m"
    (root / "novel").mkdir(parents=True)
    (root / "novel" / "results.json").write_text(json.dumps(
        {"full": {"Stirring": {"chamfer_mm_mean": 12.34, "chamfer_mm_std": 1.0, "particles": 2100, "episodes": 2,
                               "leak_fraction_predicted": 0.0, "ms_per_step": 90.0}},
         "static": {"Stirring": {"chamfer_mm_mean": 1.9, "chamfer_mm_std": 0.0, "particles": 2100, "episodes": 2,
                                 "kind": "trivial"}}}))
    (root / "novel" / "PROVENANCE.md").write_text("Measured with the current ground truth.")
    (root / "novel-projected").mkdir()  # the same suite with the projection: only its learned rows are added
    (root / "novel-projected" / "results.json").write_text(json.dumps(
        {"full": {"Stirring": {"chamfer_mm_mean": 7.5, "chamfer_mm_std": 0.5, "particles": 2100, "episodes": 2,
                               "leak_fraction_predicted": 0.0, "ms_per_step": 95.0, "density_gap_max": 0.12}},
         "static": {"Stirring": {"chamfer_mm_mean": 1.9, "chamfer_mm_std": 0.0, "particles": 2100, "episodes": 2,
                                 "kind": "trivial"}}}))
    (root / "novel-projected" / "snapshots_stirring.png").write_bytes(b"png")
    (root / "cement_mixer").mkdir()
    (root / "cement_mixer" / "cement_mixer.json").write_text(json.dumps({"ground truth": {"mean_rad_s": 1.5, "curve": [0, 1]}}))
    (root / "tunnelling").mkdir()
    (root / "tunnelling" / "tunnelling.json").write_text(json.dumps(
        {"ground truth": {"1.0": {"crossings": 0.0, "crossed": 0.0, "wall_leaks": 0.0, "floor_leaks": 0.0}},
         "full": {"4.0": {"crossings": 0.0125, "crossed": 0.31, "wall_leaks": 0.02, "floor_leaks": 0.5,
                          "step_crossings": 0.0031, "step_inside": 0.0002}},
         "carried": {"4.0": {"crossings": 0.0, "crossed": 0.0, "wall_leaks": 0.0, "floor_leaks": 0.0,
                             "step_crossings": 0.0, "step_inside": 0.0, "kind": "trivial"}}}))
    (root / "two_jugs").mkdir()
    (root / "two_jugs" / "two_jugs.json").write_text(json.dumps(
        {"together": {"chamfer_mm": 9.3, "particles": 2000, "kind": "learned",
                      "references": {"static": {"chamfer_mm": 60.0, "kind": "trivial"},
                                     "chaos_floor": {"chamfer_mm": 2.5, "kind": "floor"}}}}))
    for target, gt, closed in ((0.25, 0.27, False), (0.5, 0.41, True)):
        d = root / "pour" / f"target-{target}"
        d.mkdir(parents=True)
        (d / "report.json").write_text(json.dumps({"target": target, "fill_model": target, "fill_ground_truth": gt,
                                                   "predict_outflow": True, "closed_loop": closed,
                                                   "scene_seed": 1}))
        np.savez(d / "controls.npz", fill_model=np.linspace(0, target, 20), fill_ground_truth=np.linspace(0, gt, 20),
                 angles=np.linspace(0, 1, 20))
    assert cli.main(["report", "manipulation", "--root", str(root)]) == 0
    page = (root / "README.md").read_text()
    assert "| Stirring | full | 2100 | 12.3 ± 1.0 | 0.000 | – | 90 | 2 |" in page
    assert "| Stirring | static (trivial) | 2100 | 1.9 ± 0.0 |" in page and page.count("| Stirring | static (trivial)") == 1
    assert "| Stirring | full + projection | 2100 | 7.5 ± 0.5 | 0.000 | 12 % | 95 | 2 |" in page
    assert "Snapshots (novel-projected): `novel-projected/snapshots_stirring.png`" in page
    assert "- Stirring: full 12.3 mm is worse than the trivial static 1.9 mm." in page
    assert "> Measured with the current ground truth." in page
    assert "(no trivial rows: rerun `fluidmanip experiment cement-mixer` to add them)" in page
    assert "| ground truth | 1.500 |  |  |" in page
    assert "| full | 4× | 0.0125 | 0.310 | 0.020 | 0.500 | 0.0031 | 0.0002 |" in page
    assert "- 4×: full 0.013 is worse than the trivial carried 0." in page
    assert "| together | 2000 | 9.3 | 60.0 | 2.5 |" in page and "together 2.5 mm (best learned 3.7× it)" in page
    assert "| 0.25 | 1 |  | open (plan in the model, replayed) | predicted outflow | 0.250 | 0.270 | +0.020 |" in page
    assert "| 0.50 | 1 |  | closed (replans from the ground truth) | predicted outflow | 0.500 | 0.410 | -0.090 |" in page
    assert (root / "mpc_pours.png").stat().st_size > 5000
    assert cli.main(["report", "manipulation", "--root", str(tmp_path / "nothing")]) == 2


def test_trajectory_figure_draws_only_the_chosen_runs(tmp_path):
    from fluidmanip.reports.manipulation_page import _pours

    for name in ("closed-seed1-0.10", "target-0.10"):
        d = tmp_path / "pour" / name
        d.mkdir(parents=True)
        (d / "report.json").write_text(json.dumps({"target": 0.1, "fill_model": 0.1, "fill_ground_truth": 0.1}))
        np.savez(d / "controls.npz", fill_model=np.zeros(3), fill_ground_truth=np.zeros(3), angles=np.zeros(3))
    lines, curves = _pours(tmp_path, "closed-seed1-*")
    assert list(curves) == ["closed-seed1-0.10"] and sum("| 0.10 |" in line for line in lines) == 2
    assert cli.main(["report", "manipulation", "--root", str(tmp_path), "--figure-runs", "closed-seed1-*"]) == 0
