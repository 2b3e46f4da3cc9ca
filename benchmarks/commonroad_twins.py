"""Train, for each shared CommonRoad scenario, a learned heuristic on procedural traffic only.

Each scenario's lattice (lanes, cells, speeds, steps, car length) gets a procedural twin
(:func:`learnheur_driving.commonroad.procedural_twin`: random traffic and goal regions sized like
the scenario, never the scenario's own vehicles); PHS labels ``--scenarios`` twin problems, and the
default map-shaped model trains on them for ``--steps`` steps and is calibrated on twin validation
problems. ``benchmarks/commonroad_benchmark.py --checkpoint RUN ...`` then plans each real scenario
with the run that fits its lattice.

Usage::

    python benchmarks/commonroad_twins.py [--scenarios 400] [--steps 600] [--out runs/cr-twins]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO / "tests"))
from commonroad_benchmark import SCENARIOS  # noqa: E402
from oracles import SHARED_DATA  # noqa: E402


def main(argv=None):
    from learnheur_driving import commonroad as cr

    from learnheur.data.generation import generate
    from learnheur.explore import BackwardPHS
    from learnheur.models.training import TrainConfig, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=400)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--calibration-scenarios", type=int, default=50)
    ap.add_argument("--out", default=str(REPO / "runs" / "cr-twins"))
    ap.add_argument("--only", action="append", default=[], help="scenario names (default: all)")
    args = ap.parse_args(argv)
    done = {}
    for name in args.only or SCENARIOS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ls = cr.load_scenario(SHARED_DATA / "commonroad" / f"{name}.xml")
        twin = cr.procedural_twin(ls)
        folder = Path(args.out) / name
        t0 = time.perf_counter()
        generate(
            twin, BackwardPHS(4.25), scenarios=args.scenarios, seed=1, out=folder / "data", progress=False
        )
        t1 = time.perf_counter()
        config = TrainConfig(steps=args.steps, calibration_scenarios=args.calibration_scenarios)
        summary = train(folder / "data", folder / "run", config, progress=False)
        done[name] = {
            "twin": twin.params(),
            "generate_s": t1 - t0,
            "train_s": time.perf_counter() - t1,
            "calibration": summary.get("calibration"),
        }
        print(name, json.dumps(done[name]["calibration"]), f"{t1 - t0:.0f} s + {done[name]['train_s']:.0f} s")
    record = Path(args.out) / "twins.json"  # a run with --only keeps the other scenarios' records
    kept = json.loads(record.read_text()) if record.is_file() else {}
    record.write_text(json.dumps({**kept, **done}, indent=2) + "\n")


if __name__ == "__main__":
    main()
