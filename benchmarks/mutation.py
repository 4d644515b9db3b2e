"""Mutation testing of the modules whose numbers users compare (metrics/, zerohoi_env/rewards.py,
the readers in zerohoi_env/formats/, leaderboards/regress.py), with mutmut.

mutmut rewrites the files it mutates, so this script copies the working tree (tracked files and
untracked ones git does not ignore) to a temporary folder and runs there; the repository is never
touched. The modules, the tests and what is left alone are configured in ``pyproject.toml``'s
``[tool.mutmut]``.

    python benchmarks/mutation.py --quick      # a fixed random sample of mutants (<= 10 min, 2 cores)
    python benchmarks/mutation.py              # every mutant (~5700: hours)
    python benchmarks/mutation.py --sample 400 --seed 3 --keep

Each surviving mutant is printed as its diff; the last line is
``RESULT mutants=.. killed=.. survived=.. kill_rate=..``. Not run in CI (too slow).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUICK_SAMPLE = 150
KILLED = {"killed", "timeout", "caught by type check", "segfault"}

_GENERATE = """
import os
from mutmut.__main__ import (copy_also_copy_files, copy_src_dir, create_mutants, set_mutant_under_test,
                             setup_source_paths, store_lines_covered_by_tests)
set_mutant_under_test("mutant_generation")
os.makedirs("mutants", exist_ok=True)
copy_src_dir(); copy_also_copy_files(); setup_source_paths(); store_lines_covered_by_tests()
create_mutants(int(os.environ.get("MUTATION_JOBS", "2")))
"""


def copy_working_tree(dest: Path) -> None:
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT, check=True, capture_output=True
    ).stdout
    for rel in filter(None, listed.decode().split("\0")):
        src = ROOT / rel
        if src.is_file() and "mutants" not in Path(rel).parts[:1]:
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def mutant_results(work: Path) -> dict[str, int | None]:
    out: dict[str, int | None] = {}
    for meta in sorted((work / "mutants").rglob("*.meta")):
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help=f"run a fixed random sample of {QUICK_SAMPLE} mutants")
    parser.add_argument("--sample", type=int, default=None, help="run this many randomly chosen mutants")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel mutant runs (default 2)")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copy (its path is printed)")
    args = parser.parse_args(argv)
    sample = args.sample if args.sample is not None else (QUICK_SAMPLE if args.quick else None)
    mutmut = shutil.which("mutmut")
    if mutmut is None:
        print("mutmut is not installed: pip install mutmut==3.8.1 (the 'test' extra)", file=sys.stderr)
        return 2
    start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="zerohoi-mutation-"))
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), MUTATION_JOBS=str(args.jobs), PYTHONHASHSEED="0")
    env["ZEROHOI_CACHE"] = str(work / ".cache")  # the metrics' disk caches stay out of the user's cache
    try:
        copy_working_tree(work)
        subprocess.run([sys.executable, "-c", _GENERATE], cwd=work, env=env, check=True, stdout=subprocess.DEVNULL)
        names = sorted(mutant_results(work))
        chosen = names if sample is None or sample >= len(names) else sorted(random.Random(args.seed).sample(names, sample))
        print(f"{len(names)} mutants generated; running {len(chosen)} (seed {args.seed}) in {work}", flush=True)
        run = subprocess.run([mutmut, "run", "--max-children", str(args.jobs), *chosen], cwd=work, env=env, capture_output=True, text=True)
        results = mutant_results(work)
        from mutmut.stats import status_by_exit_code

        status = {n: status_by_exit_code[results.get(n)] for n in chosen}
        if run.returncode != 0 and all(s == "not checked" for s in status.values()):
            print(run.stdout[-4000:], run.stderr[-4000:], sep="\n", file=sys.stderr)
            print("mutmut run failed before testing any mutant", file=sys.stderr)
            return 1
        killed = [n for n in chosen if status[n] in KILLED]
        survived = [n for n in chosen if status[n] not in KILLED]
        for name in survived:
            shown = subprocess.run([mutmut, "show", name], cwd=work, env=env, capture_output=True, text=True).stdout
            diff = [line for line in shown.splitlines() if line.startswith(("-", "+")) and not line.startswith(("---", "+++"))]
            print(f"SURVIVED ({status[name]}) {name}")
            for line in diff:
                print(f"    {line.strip()[:160]}")
        rate = len(killed) / len(chosen) if chosen else float("nan")
        print(
            f"RESULT mutants={len(chosen)} killed={len(killed)} survived={len(survived)} kill_rate={rate:.3f} "
            f"generated={len(names)} seed={args.seed} seconds={time.perf_counter() - start:.0f}"
        )
        return 0
    finally:
        if args.keep:
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
