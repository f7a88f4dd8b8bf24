"""`make mutants`: mutation testing of the core modules with mutmut, on their fast tests.

Each group of ``tests/mutation/mutants.toml`` runs in its own scratch copy of the tree (``fluidmanip/``,
``tests/``, ``pyproject.toml``) under ``--work`` (default ``/tmp/fluidmanip-mutants``): mutmut mutates only the
group's modules and runs only the group's tests, so nothing in the working tree changes while it runs. The tiny
training dataset of the tests is generated once, from the unmutated tree, and reused by every group
(``FLUIDMANIP_TEST_TINY_DATASET``, read by ``tests/conftest.py``).

Writes ``results/mutants/mutants.json`` (per group: mutmut's counts, every mutant's status, survivors' diffs) and
``results/mutants/README.md`` (kill rates, survivors with their justification from ``justified.toml``, what was
not covered). ``--only a,b`` reruns those groups and keeps the others' last results.

    python tests/mutation/run.py [--only graph,windows] [--children 2] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
OUT = ROOT / "results" / "mutants"
MUTMUT = Path(sys.executable).with_name("mutmut")


def tiny_dataset(work: Path) -> Path:
    """The tests' tiny dataset, generated once from the unmutated tree."""
    path = work / "tiny" / "tiny.h5"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        code = ("import sys; sys.path.insert(0, 'tests'); from pathlib import Path; "
                "from learned_fixtures import write_tiny_scene; from fluidmanip.data.generate import generate; "
                f"d = Path({str(path.parent)!r}); generate(str(write_tiny_scene(d)), 2, 0, d / 'tiny.h5', progress=False)")
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
    return path


def scratch_copy(group: dict, work: Path) -> Path:
    d = work / group["name"]
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "fluidmanip", d / "fluidmanip", ignore=ignore)
    shutil.copytree(ROOT / "tests", d / "tests", ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", d / "pyproject.toml")
    args = ["-p no:cacheprovider", "-q"] + [f"--deselect {t}" for t in group.get("deselect", [])]
    lines = ["[mutmut]", "source_paths = fluidmanip/", "only_mutate ="] + [f"    {m}" for m in group["mutate"]]
    lines += ["pytest_add_cli_args_test_selection ="] + [f"    {t}" for t in group["tests"]]
    lines += ["pytest_add_cli_args ="] + [f"    {a}" for a in " ".join(args).split(" ")]
    (d / "setup.cfg").write_text("\n".join(lines) + "\n")
    return d


def run_group(group: dict, work: Path, children: int, env: dict) -> dict:
    d = scratch_copy(group, work)
    with open(d / "run.log", "w") as log:
        r = subprocess.run(["nice", "-n", "19", str(MUTMUT), "run", "--max-children", str(children)], cwd=d, env=env,
                           stdout=log, stderr=subprocess.STDOUT)
    return collect(group, d, env, r.returncode)


def collect(group: dict, d: Path, env: dict, returncode: int | None) -> dict:
    """mutmut's counts, every mutant's status and the survivors' diffs of the run in ``d``."""
    import configparser

    cfg = configparser.ConfigParser()
    cfg.read(d / "setup.cfg")
    group = {**group, "tests": [t for t in cfg.get("mutmut", "pytest_add_cli_args_test_selection").split("\n") if t]}
    subprocess.run([str(MUTMUT), "export-cicd-stats"], cwd=d, env=env, capture_output=True)
    stats_file = d / "mutants" / "mutmut-cicd-stats.json"
    stats = json.loads(stats_file.read_text()) if stats_file.is_file() else {}
    listing = subprocess.run([str(MUTMUT), "results", "--all", "true"], cwd=d, env=env, capture_output=True, text=True).stdout
    status = {}
    for line in listing.splitlines():
        name, _, state = line.strip().rpartition(": ")
        if name:
            status[name] = state
    if status:  # every mutant's last verdict (the CI/CD stats count only the last `mutmut run`'s mutants)
        stats = {"total": len(status)}
        for state in status.values():
            key = state.replace(" ", "_")
            stats[key] = stats.get(key, 0) + 1
    survivors = [name for name, state in status.items() if state in ("survived", "suspicious")]
    return {"mutate": group["mutate"], "tests": group["tests"], "deselect": group.get("deselect", []),
            "returncode": returncode, "stats": stats, "status": status, "survivor_diffs": mutant_diffs(d, survivors)}


def mutant_diffs(d: Path, names: list[str]) -> dict[str, str]:
    """Unified diffs of mutants against their originals, read from mutmut's mutated sources (``x_f__mutmut_orig``
    beside ``x_f__mutmut_N`` in ``mutants/<module>.py``): what ``mutmut show`` prints, without a process per mutant."""
    import ast
    import difflib

    functions: dict[str, str] = {}
    for name in names:
        module = name.rsplit(".", 1)[0]
        if module in functions:
            continue
        path = d / "mutants" / (module.replace(".", "/") + ".py")
        source = path.read_text() if path.is_file() else ""
        lines = source.splitlines()
        for node in ast.walk(ast.parse(source)) if source else ():
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "__mutmut_" in node.name:
                start = min([node.lineno] + [x.lineno for x in node.decorator_list])
                functions[f"{module}.{node.name}"] = "\n".join(lines[start - 1:node.end_lineno])
        functions[module] = ""
    out = {}
    for name in names:
        orig = functions.get(name.rsplit("__mutmut_", 1)[0] + "__mutmut_orig", "")
        mutant = functions.get(name, "")
        strip = lambda text, n: text.replace(n.rsplit(".", 1)[1], "f")  # noqa: E731  (the names differ by design)
        out[name] = "\n".join(difflib.unified_diff(strip(orig, name.rsplit("__mutmut_", 1)[0] + "__mutmut_orig").splitlines(),
                                                   strip(mutant, name).splitlines(), "original", "mutant", lineterm="", n=1))
    return out


def kill_rate(stats: dict) -> tuple[int, int]:
    """(detected, tested): killed or timed out, out of the mutants some test ran on."""
    detected = stats.get("killed", 0) + stats.get("timeout", 0) + stats.get("segfault", 0)
    tested = detected + stats.get("survived", 0) + stats.get("suspicious", 0)
    return detected, tested


def write_report(results: dict, justified: dict) -> None:
    order = [g["name"] for g in tomllib.loads((HERE / "mutants.toml").read_text())["group"]]
    lines = ["# Mutation testing of the core modules", "",
             "Written by `make mutants` (`tests/mutation/run.py`, mutmut, groups in `tests/mutation/mutants.toml`). Each",
             "group mutates its modules and runs only the listed fast tests; a mutant is *detected* when a test fails",
             "or times out. *No tests*: mutants in code that the group's tests never call (not counted in the rate).",
             "Survivors are either justified in `tests/mutation/justified.toml` (an equivalent mutant, or behaviour",
             "that no test should pin) or listed as open.", "",
             "| group | modules | tests | mutants | detected | survived | justified | open | no tests | kill rate |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    all_det = all_tested = all_just = all_open = 0
    notes = []
    for name in [n for n in order if n in results]:
        r = results[name]
        s = r["stats"]
        det, tested = kill_rate(s)
        just = sum(1 for m in r["survivor_diffs"] if m in justified)
        open_ = len(r["survivor_diffs"]) - just
        all_det, all_tested, all_just, all_open = all_det + det, all_tested + tested, all_just + just, all_open + open_
        rate = f"{100.0 * det / tested:.1f} %" if tested else "-"
        lines.append(f"| {name} | {', '.join(f'`{m}`' for m in r['mutate'])} | {', '.join(f'`{t}`' for t in r['tests'])} | "
                     f"{s.get('total', 0)} | {det} | {s.get('survived', 0) + s.get('suspicious', 0)} | {just} | {open_} | "
                     f"{s.get('no_tests', 0)} | {rate} |")
        if r.get("note"):
            notes.append(f"{name}: {r['note']}")
    if all_tested:
        lines += ["", f"**All groups: {all_det} of {all_tested} tested mutants detected ({100.0 * all_det / all_tested:.1f} %).** "
                  f"Of the {all_just + all_open} survivors, {all_just} are justified (`tests/mutation/justified.toml`) and "
                  f"{all_open} are open; counting the justified ones as equivalent, {100.0 * all_det / max(all_tested - all_just, 1):.1f} % "
                  "of the others are detected."]
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    not_run = [n for n in order if n not in results]
    if not_run:
        lines += ["", f"Groups configured but not in this report (not run yet on this machine): {', '.join(not_run)}; "
                  f"`make mutants MUTANTS={','.join(not_run)}` adds them."]
    lines += ["", "Out of scope: generation and the ground truth (Warp kernels; their checks are whole simulations). The",
              "`training` group's tests train tiny models (seconds per mutant, hours for the group). The tests column",
              "is what each group's run used: tests added after a run count only once the group is run again."]
    lines += ["", "## Survivors", ""]
    for name in [n for n in order if n in results]:
        surv = {k: v for k, v in results[name]["survivor_diffs"].items()}
        if not surv:
            continue
        lines += [f"### {name}", ""]
        for mutant, diff in sorted(surv.items()):
            why = justified.get(mutant)
            lines += [f"- `{mutant}`: " + (f"justified: {why}" if why else "**open**"), "", "```diff",
                      "\n".join(l for l in diff.strip().splitlines() if not l.startswith("#")), "```", ""]
    OUT.mkdir(parents=True, exist_ok=True)
    tmp = OUT / "README.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, OUT / "README.md")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", default="", help="comma-separated group names (default: all)")
    p.add_argument("--children", type=int, default=2, help="parallel mutant runs")
    p.add_argument("--work", type=Path, default=Path("/tmp/fluidmanip-mutants"), help="scratch folder")
    p.add_argument("--collect", action="store_true", help="only gather the results of the groups' finished runs in --work")
    args = p.parse_args(argv)
    groups = tomllib.loads((HERE / "mutants.toml").read_text())["group"]
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - {g["name"] for g in groups}
        if unknown:
            p.error(f"unknown group(s): {', '.join(sorted(unknown))}")
        groups = [g for g in groups if g["name"] in wanted]
    justified = tomllib.loads((HERE / "justified.toml").read_text()).get("mutant", {})
    results_file = OUT / "mutants.json"
    results = json.loads(results_file.read_text()) if results_file.is_file() else {}
    args.work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE", OMP_NUM_THREADS="1",
               FLUIDMANIP_TEST_TINY_DATASET=str(tiny_dataset(args.work)))
    for g in groups:
        print(f"mutants: {g['name']} ({', '.join(g['mutate'])})", flush=True)
        results[g["name"]] = collect(g, args.work / g["name"], env, None) if args.collect else run_group(g, args.work, args.children, env)
        det, tested = kill_rate(results[g["name"]]["stats"])
        print(f"  {det} of {tested} detected", flush=True)
        OUT.mkdir(parents=True, exist_ok=True)
        tmp = results_file.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(results, indent=1, sort_keys=True))
        os.replace(tmp, results_file)
        write_report(results, justified)
    return 0


if __name__ == "__main__":
    sys.exit(main())
