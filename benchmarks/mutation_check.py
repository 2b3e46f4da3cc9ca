"""Mutation check of the guarantees: break each one on purpose and see the test suite fail.

Each mutation edits one line of the library in the working tree, runs the tests that should catch it
(``pytest -x``), and restores the file whatever happens (also on Ctrl-C). A mutation the tests do
not catch is a guarantee without a test: the script exits 1 naming it.

Mutations:

a. the eps clip's upper bound removed (``BoundedHeuristic._clip`` keeps only the floor);
b. the label of every CLOSED PHS sample off by one (``explore.from_search``);
c. the compiled engine's tie-break flipped (smaller ``g`` first instead of larger);
d. a checkpoint loaded without its domain check (``LearnedHeuristic._check``).

Usage::

    python benchmarks/mutation_check.py [--only a,c]

Writes ``benchmarks/results/mutation_check.md``. Run it on a clean checkout (it refuses a tree whose
mutated files have uncommitted changes).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

MUTATIONS = {
    "a": (
        "the eps clip's upper bound removed",
        "learnheur/heuristics/base.py",
        "return np.minimum(np.maximum(val, lo), self.eps * lo)",
        "return np.maximum(val, lo)",
        ["tests/test_astar.py", "tests/test_compiled.py", "tests/test_learning.py"],
    ),
    "b": (
        "CLOSED PHS labels off by one",
        "learnheur/explore/explorers.py",
        'return Exploration(problem, [state_of(v) for v in nodes.tolist()], a["g"][nodes], exact, search)',
        'return Exploration(problem, [state_of(v) for v in nodes.tolist()], a["g"][nodes] + exact, exact, search)',
        ["tests/test_explore.py", "tests/test_dataset.py"],
    ),
    "c": (
        "the compiled engine's tie-break flipped",
        "learnheur/search/compiled.py",
        "return fa < fb or (fa == fb and (ga > gb or (ga == gb and ia > ib)))",
        "return fa < fb or (fa == fb and (ga < gb or (ga == gb and ia > ib)))",
        ["tests/test_compiled.py", "tests/test_astar.py"],
    ),
    "d": (
        "a checkpoint loaded without its domain check",
        "learnheur/heuristics/learned.py",
        "check_compatible(self.metadata, domain, where=self.checkpoint)",
        "pass  # mutated: no domain check",
        ["tests/test_checkpoints.py", "tests/test_learning.py", "tests/test_field_model.py"],
    ),
}


def _run(tests: list[str]) -> tuple[bool, str, float]:
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    failed = re.findall(r"^FAILED (\S+)", res.stdout, re.M)
    return (
        res.returncode != 0,
        (failed[0] if failed else res.stdout.strip().splitlines()[-1]),
        time.perf_counter() - t0,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated mutation letters (default: all)")
    args = ap.parse_args(argv)
    letters = args.only.split(",") if args.only else list(MUTATIONS)
    dirty = subprocess.run(
        ["git", "status", "--porcelain", *{MUTATIONS[k][1] for k in letters}],
        cwd=REPO,
        capture_output=True,
        text=True,
    ).stdout.strip()
    if dirty:
        print(f"refusing: uncommitted changes in\n{dirty}", file=sys.stderr)
        return 2
    rows, uncaught = [], []
    for k in letters:
        what, rel, old, new, tests = MUTATIONS[k]
        path = REPO / rel
        original = path.read_text()
        if original.count(old) != 1:
            raise SystemExit(f"mutation {k}: the line to mutate is not found exactly once in {rel}")
        try:
            path.write_text(original.replace(old, new))
            caught, first, seconds = _run(tests)
        finally:
            path.write_text(original)
        rows.append((k, what, caught, first, seconds))
        print(
            f"{k}. {what}: {'caught by ' + first if caught else 'NOT CAUGHT'} ({seconds:.0f} s)", flush=True
        )
        if not caught:
            uncaught.append(k)
    lines = [
        "# Mutation check of the guarantees",
        "",
        "`python benchmarks/mutation_check.py`: each mutation breaks one guarantee in the working tree, "
        "runs the tests that should catch it with `pytest -x`, and restores the file.",
        "",
        "| mutation | caught | first failing test | seconds |",
        "|---|---|---|---|",
    ]
    for k, what, caught, first, seconds in rows:
        lines.append(f"| {k}. {what} | {'yes' if caught else '**no**'} | `{first}` | {seconds:.0f} |")
    out = REPO / "benchmarks" / "results" / "mutation_check.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 1 if uncaught else 0


if __name__ == "__main__":
    raise SystemExit(main())
