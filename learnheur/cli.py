"""The ``learnheur`` command. Its verbs follow the pipeline: domains, generate, train, evaluate, calibrate, reproduce.

Bad input exits with status 2 and one line naming the problem, never a traceback
(set ``LEARNHEUR_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]


class CLIError(Exception):
    """Bad command-line input; reported as one line."""


def _size(text: str) -> Any:
    parts = text.lower().replace(",", "x").split("x")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be N or HxW, got {text!r}") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) == 2:
        return vals
    raise argparse.ArgumentTypeError(f"size must be N or HxW, got {text!r}")


def _param(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--param takes KEY=VALUE, got {text!r}")
    try:
        return key.replace("-", "_"), json.loads(value)
    except ValueError:
        return key.replace("-", "_"), value


def add_domain_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("domain")
    g.add_argument(
        "--domain",
        default=None,
        help="registered domain id (default: GridWorld-v0; for a command given a checkpoint, the "
        "checkpoint's domain with its parameters)",
    )
    g.add_argument("--size", type=_size, help="map size, N or HxW")
    g.add_argument("--density", type=float, help="obstacle probability of sampled maps")
    g.add_argument("--connectivity", type=int, help="4 or 8")
    g.add_argument("--diagonal-cost", type=float, help="cost of a diagonal move (8-connected)")
    g.add_argument("--map", dest="map_file", help="a MovingAI .map or MP-dataset .npz to draw problems on")
    g.add_argument("--map-split", help="train, val or test (MP .npz)")
    g.add_argument(
        "-p",
        "--param",
        dest="params",
        type=_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other domain parameter (VALUE is parsed as JSON when it can be)",
    )


def domain_overrides(args: argparse.Namespace) -> dict[str, Any]:
    over = {
        k: getattr(args, k)
        for k in ("size", "density", "connectivity", "diagonal_cost", "map_file", "map_split")
        if getattr(args, k, None) is not None
    }
    over.update(dict(args.params))
    return over


def make_domain(args: argparse.Namespace, checkpoint: str | None = None):
    """The domain the options name; without ``--domain``, ``checkpoint``'s domain (its parameters,
    then the options' overrides), else GridWorld-v0."""
    import learnheur

    if args.domain is None and checkpoint is not None:
        meta = _checkpoint_domain(checkpoint)
        if meta is not None:
            return learnheur.make(meta["id"], **{**meta["params"], **domain_overrides(args)})
    return learnheur.make(args.domain or "GridWorld-v0", **domain_overrides(args))


def _checkpoint_domain(checkpoint: str) -> dict | None:
    """The ``{"id", "params"}`` a checkpoint was trained on, or ``None`` when it cannot be read here
    (the loader names the problem later)."""
    try:
        from learnheur.models.checkpoint import load_checkpoint
    except ImportError:
        return None
    path = Path(checkpoint)
    path = path / "model.pt" if path.is_dir() else path
    if not path.is_file():
        return None
    try:
        return load_checkpoint(path, map_location="cpu")["metadata"]["domain"]
    except Exception:  # noqa: BLE001 - LearnedHeuristic reports a bad checkpoint with its own message
        return None


def _cmd_domains(args: argparse.Namespace) -> int:
    import learnheur
    from learnheur.registry import spec

    for did in learnheur.list_domains():
        s = spec(did)
        defaults = ", ".join(f"{k}={v!r}" for k, v in s.defaults.items())
        print(f"{did:<24} {s.target}  ({defaults})" if args.verbose else did)
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from learnheur.data import generate
    from learnheur.data.dataset import dataset_summary
    from learnheur.explore import make_explorer

    domain = make_domain(args)
    params: dict[str, Any] = {}
    if args.explorer == "phs":
        from learnheur.explore.explorers import DEFAULT_K_EXPL

        k = DEFAULT_K_EXPL if args.k_expl is None else args.k_expl
        params = {"k_expl": k, "include_open": not args.no_open}
    elif args.k_expl is not None or args.no_open:
        raise CLIError(f"--k-expl and --no-open apply to --explorer phs only, not {args.explorer!r}")
    explorer = make_explorer(args.explorer, **params)
    t0 = time.perf_counter()
    generate(
        domain,
        explorer,
        scenarios=args.scenarios,
        seed=args.seed,
        out=args.out,
        workers=args.workers,
        shard_size=args.shard_size,
        progress=not args.quiet,
    )
    elapsed = time.perf_counter() - t0
    summary = dataset_summary(args.out, verify=False)  # one shard at a time: any size fits
    summary["seconds"] = round(elapsed, 2)
    summary["out"] = str(args.out)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        width = max(map(len, summary))
        for k, v in summary.items():
            print(f"{k:<{width}}  {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    import learnheur

    parser = argparse.ArgumentParser(
        prog="learnheur", description="Learn eps-admissible heuristics for search."
    )
    parser.add_argument("--version", action="version", version=f"learnheur {learnheur.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("domains", help="list the registered domain ids")
    p.add_argument("-v", "--verbose", action="store_true", help="also show entry points and defaults")
    p.set_defaults(func=_cmd_domains)

    p = sub.add_parser("generate", help="explore sampled problems and write a dataset")
    add_domain_options(p)
    p.add_argument("--explorer", default="phs", choices=["phs", "optimal-path", "dijkstra"])
    p.add_argument("--k-expl", type=float, default=None, help="PHS prolongation factor (default 4.25)")
    p.add_argument("--no-open", action="store_true", help="PHS: drop OPEN nodes (upper-bound labels)")
    p.add_argument("--scenarios", type=int, default=531, help="number of problems (default 531, the paper's)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", required=True, help="dataset folder (resumed if it holds the same configuration)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores; 1: in-process)")
    p.add_argument("--shard-size", type=int, default=32, help="scenarios per shard")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("train", help="train a cost-to-go model on a dataset (needs torch)")
    p.add_argument(
        "--data",
        required=True,
        action="append",
        help="training dataset folder (from 'generate'); repeat it to train one map-shaped model on "
        "several (one domain and encoder; map sizes, densities and families may differ)",
    )
    p.add_argument(
        "--data-test", help="test dataset folder; default: hold out --test-fraction of the scenarios"
    )
    p.add_argument(
        "--preset",
        default="auto",
        choices=["auto", "paper"],
        help="defaults for every option left out: auto (what the measurements chose: a map-shaped "
        "field-unet where the domain has a field encoder, calibrated at the end) or paper (the paper's CNN, "
        "4096 steps of 1024)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="paper-cnn (per state), or field-cnn / field-unet (map-shaped: one pass per map and goal); "
        "default: the preset's",
    )
    p.add_argument("--steps", type=int, default=None, help="default: 3600 map-shaped, 4096 per state")
    p.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="samples per step (default 1024); map-shaped models: problems (default 32)",
    )
    p.add_argument(
        "--param",
        default="factor",
        choices=["factor", "ratio", "absolute"],
        help="field-cnn output parametrisation",
    )
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--lr-schedule",
        default=None,
        choices=["constant", "cosine"],
        help="constant (the paper's) or cosine to 0; default: cosine map-shaped, constant per state",
    )
    p.add_argument(
        "--loss-a", type=float, default=-2.5, help="asymmetry of the loss (a < 0 punishes over-estimates)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--test-fraction", type=float, default=0.1)
    p.add_argument("--eval-every", type=int, default=64)
    p.add_argument(
        "--eval-problems",
        type=int,
        default=256,
        help="map-shaped models: held-out problems the test loss is computed on (a fixed subset)",
    )
    p.add_argument("--checkpoint-every", type=int, default=256)
    p.add_argument("--exact-only", action="store_true", help="drop upper-bound (OPEN) labels")
    p.add_argument(
        "--augment",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="map-shaped models: turn each batch by one of the map's 8 rotations and reflections "
        "(default: on for domains whose fields are symmetric, e.g. GridWorld-v0)",
    )
    p.add_argument(
        "--precision",
        choices=("fp32", "bf16"),
        default="fp32",
        help="arithmetic of the training step's forward pass: bf16 autocasts convolutions to bfloat16 "
        "(faster on CPUs with AVX512-BF16 and on GPUs; weights, loss and inference stay float32)",
    )
    p.add_argument(
        "--calibrate",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="after training, choose the inflation on validation scenarios and record it in the run "
        "(default: on for map-shaped models)",
    )
    p.add_argument(
        "--calibration-scenarios", type=int, default=100, help="validation problems for --calibrate"
    )
    p.add_argument(
        "--calibration-seed", type=int, default=2000, help="their seed: one no dataset or test uses"
    )
    p.add_argument("--calibration-eps", type=float, default=2.0, help="the eps to calibrate at")
    p.add_argument(
        "--calibration-confidence",
        type=float,
        help="hold the upper confidence bound of the mean cost (e.g. 0.9) to 1.01, as calibrate --confidence",
    )
    p.add_argument(
        "--calibration-predict",
        type=int,
        metavar="M",
        help="with --calibration-confidence: the prediction bound over M fresh problems, as calibrate --predict",
    )
    p.add_argument(
        "--calibration-bound",
        choices=("normal", "bootstrap-t"),
        default="normal",
        help="how that bound is taken, as calibrate --bound",
    )
    p.add_argument(
        "--clip",
        choices=("h_adm", "base"),
        help="the clip to calibrate and record: [h_adm, eps h_adm] or [base, eps base] (the bound a "
        "map-shaped model builds on); default: both where the base is not h_adm, keeping the better",
    )
    p.add_argument(
        "--symmetrize",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="record that the run's field is averaged over the map's 8 symmetries at inference "
        "(default: on for symmetric domains)",
    )
    p.add_argument("--device", default="cpu", help="cpu, cuda or auto")
    p.add_argument(
        "--domain-param",
        type=_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a parameter of the dataset's domain that leaves its labels as they are, "
        'e.g. field_base="any-lane" for Highway-v0 (repeatable; VALUE parsed as JSON)',
    )
    p.add_argument(
        "--model-param",
        type=_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the model's constructor, e.g. width=32 (repeatable; VALUE parsed as JSON)",
    )
    p.add_argument("--threads", type=int, help="CPU threads (default: all cores)")
    p.add_argument(
        "--init",
        help="fine-tune: start from this run's model (a run folder, checkpoint or pretrained:NAME) "
        "instead of a fresh one",
    )
    p.add_argument("--out", required=True, help="run folder (resumed if it holds the same configuration)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "evaluate", help="A* with h_adm, learned checkpoints and the oracle, per eps (needs torch)"
    )
    add_domain_options(p)
    p.add_argument(
        "--checkpoint", action="append", default=[], help="a training run folder or checkpoint (repeatable)"
    )
    p.add_argument("--scenarios", type=int, default=100)
    p.add_argument("--seed", type=int, default=1000, help="scenario seed: use one no training set used")
    p.add_argument("--eps", default="1,1.5,2,2.5,3,3.5", help="comma-separated eps values >= 1")
    p.add_argument("--no-oracle", action="store_true", help="skip the exact-cost-to-go row")
    p.add_argument(
        "--precompute",
        choices=["auto", "always", "never"],
        default="auto",
        help="evaluate the model on every state of a problem at once: auto (when it has at most 10,000 "
        "states), always, or never (one batch per expansion)",
    )
    p.add_argument(
        "--inflation",
        default="auto",
        help="auto (what each run recorded when training calibrated it, else 1), a factor > 0 every "
        "checkpoint's values are multiplied by before the clip (1: the raw model), or 'calibrated' "
        "(the factor 'learnheur calibrate' chose for each checkpoint)",
    )
    _add_symmetrize(p)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", required=True)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser(
        "calibrate",
        help="choose a checkpoint's inflation factor on held-out scenarios (needs torch)",
    )
    add_domain_options(p)
    p.add_argument("--checkpoint", required=True, help="a training run folder or checkpoint")
    p.add_argument("--eps", type=float, default=2.0, help="the eps to calibrate at (default 2)")
    p.add_argument(
        "--target-cost", type=float, default=1.01, help="largest mean cost / optimal allowed (default 1.01)"
    )
    p.add_argument(
        "--factors",
        help="comma-separated factors > 0 (default 1,1.1,...,1.5,1.75,2; below 1 shrinks the field "
        "towards h_adm)",
    )
    p.add_argument(
        "--confidence",
        type=float,
        help="hold the upper confidence bound of the mean cost (e.g. 0.9), not the mean, to the target",
    )
    p.add_argument(
        "--predict",
        type=int,
        metavar="M",
        help="with --confidence: hold the upper prediction bound of the mean cost over M fresh problems "
        "(the size of the test set the budget will be judged on) to the target",
    )
    p.add_argument(
        "--bound",
        choices=("normal", "bootstrap-t"),
        default="normal",
        help="how --confidence's bound is taken: the normal approximation, or the studentized bootstrap "
        "(keeps its level on skewed cost ratios)",
    )
    p.add_argument(
        "--min-optimal",
        type=float,
        help="also require this share of optimal paths (e.g. 0.95, Neural A*'s Opt); "
        "'--target-cost inf' holds this criterion alone",
    )
    _add_symmetrize(p)
    p.add_argument(
        "--clip",
        choices=("h_adm", "base"),
        default="h_adm",
        help="calibrate the values clipped to [h_adm, eps h_adm] (default) or to [base, eps base], "
        "the bound a map-shaped model builds on",
    )
    p.add_argument("--scenarios", type=int, default=100)
    p.add_argument(
        "--seed", type=int, default=2000, help="scenario seed: one neither training nor evaluation uses"
    )
    p.add_argument("--device", default="cpu")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser(
        "plan",
        help="plan queries on a map with a heuristic, side by side with h_adm; writes a PNG of both searches",
    )
    p.add_argument(
        "map",
        help="a MovingAI .map (queries from its .scen beside it), an MP-dataset .npz, an occupancy "
        ".png (dark = blocked) or .npy (True = blocked), or generated:FAMILY:SIZE (e.g. generated:rooms:64)",
    )
    p.add_argument("--scen", help="a MovingAI .scen file of queries (default: MAP.scen when it exists)")
    p.add_argument(
        "--queries", type=int, default=None, help="use the first N queries (default: all, or 32 random)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of random queries and generated maps")
    p.add_argument(
        "--heuristic",
        default="pretrained:gridworld-4",
        help="h_adm, weighted, landmarks[:K], oracle, pretrained:NAME or a run folder (default: "
        "pretrained:gridworld-4)",
    )
    p.add_argument("--eps", type=float, default=2.0)
    p.add_argument(
        "--landmarks",
        type=int,
        default=32,
        help="also the differential heuristic on K landmarks, the strongest hand-made bound (0: none)",
    )
    p.add_argument("--connectivity", type=int, default=4, help="4 or 8 (8: octile, no corner cutting)")
    p.add_argument("--mpd-split", default="test", help="MP .npz: train, val or test (default test)")
    p.add_argument("--png", help="where to draw both searches of the query with the most h_adm expansions")
    p.add_argument("--json", dest="json_out", help="write every query's numbers to this file")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("reproduce", help="the paper's experiment end to end (needs torch and matplotlib)")
    add_domain_options(p)
    p.add_argument("--out", required=True)
    p.add_argument(
        "--quick", action="store_true", help="the same pipeline at a small scale (minutes on 2 cores)"
    )
    for name, typ in (
        ("scenarios", int),
        ("steps", int),
        ("batch-size", int),
        ("test-scenarios", int),
        ("k-expl", float),
        ("seed", int),
        ("test-seed", int),
        ("workers", int),
    ):
        p.add_argument(f"--{name}", type=typ, help="override the paper's default")
    p.add_argument("--eps", help="comma-separated eps values (default 1,1.5,...,3.5)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_reproduce)
    return parser


def _add_symmetrize(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--symmetrize",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="map-shaped models on symmetric domains: average the field over the map's 8 rotations and "
        "reflections (about 8x the inference); default: what the run recorded",
    )


def _ratio_list(text: str, option: str = "--eps", *, positive: bool = False) -> list[float]:
    """Comma-separated finite numbers >= 1 (eps values), or > 0 where ``positive`` (inflation
    factors), from option ``option``."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CLIError(f"{option} takes comma-separated numbers, got {text!r}") from None
    ok, what = ((lambda v: v > 0), "> 0") if positive else ((lambda v: v >= 1), ">= 1")
    if not values or any(not (ok(v) and math.isfinite(v)) for v in values):
        raise CLIError(f"every {option} value must be a finite number {what}, got {text!r}")
    return values


def _cmd_train(args: argparse.Namespace) -> int:
    from learnheur.models.training import TrainConfig, train

    config = TrainConfig(
        preset=args.preset,
        model=args.model,
        steps=args.steps,
        batch_size=args.batch_size,
        param=args.param,
        lr=args.lr,
        lr_schedule=args.lr_schedule,
        loss_a=args.loss_a,
        seed=args.seed,
        test_fraction=args.test_fraction,
        eval_every=args.eval_every,
        eval_problems=args.eval_problems,
        checkpoint_every=args.checkpoint_every,
        exact_only=args.exact_only,
        model_params=dict(args.model_param) if args.model_param else None,
        domain_params=dict(args.domain_param) if args.domain_param else None,
        augment=args.augment,
        precision=args.precision,
        calibrate=args.calibrate,
        calibration_scenarios=args.calibration_scenarios,
        calibration_seed=args.calibration_seed,
        calibration_eps=args.calibration_eps,
        calibration_confidence=args.calibration_confidence,
        calibration_predict=args.calibration_predict,
        calibration_bound=args.calibration_bound,
        clip=args.clip,
        symmetrize=args.symmetrize,
        init=args.init,
    )
    summary = train(
        args.data,
        args.out,
        config,
        data_test=args.data_test,
        device=args.device,
        threads=args.threads,
        progress=not args.quiet,
    )
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "model",
                    "steps",
                    "train_seconds",
                    "train_samples",
                    "test_samples",
                    "final",
                    "constant_baseline",
                    "calibration",
                )
                if k in summary
            },
            indent=2,
        )
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learnheur._io import write_json_atomic
    from learnheur.experiments.evaluate import evaluate
    from learnheur.heuristics.learned import LearnedHeuristic
    from learnheur.models.checkpoint import check_compatible

    domain = make_domain(args, args.checkpoint[0] if args.checkpoint else None)
    heuristics = {}
    inflation = _inflation(args.inflation)
    for ck in args.checkpoint:
        h = LearnedHeuristic(
            ck,
            precompute={"auto": None, "always": True, "never": False}[args.precompute],
            device=args.device,
            inflation=inflation,
            symmetrize=args.symmetrize,
        )
        check_compatible(h.metadata, domain, where=ck)  # fail before any search, naming the checkpoint
        if h.name in heuristics:
            raise CLIError(f"two checkpoints are named {h.name!r}; give their run folders different names")
        heuristics[h.name] = h
    res = evaluate(
        domain,
        heuristics,
        scenarios=args.scenarios,
        seed=args.seed,
        eps=_ratio_list(args.eps),
        oracle=not args.no_oracle,
        progress=not args.quiet,
    )
    out = Path(args.out)
    write_json_atomic(out / "results.json", res)
    cols = [
        "heuristic",
        "eps",
        "expanded_total",
        "expanded_ratio_total",
        "cost_ratio_mean",
        "cost_ratio_max",
        "optimal_fraction",
    ]
    print("  ".join(f"{c:>20}" for c in cols))
    for r in res["rows"]:
        print("  ".join(f"{r[c]:>20.4g}" if isinstance(r[c], float) else f"{r[c]:>20}" for c in cols))
    print(f"written {out / 'results.json'}")
    return 0


def _inflation(text: str) -> float | str:
    if text in ("calibrated", "auto"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise CLIError(f"--inflation takes auto, a number > 0 or 'calibrated', got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise CLIError(f"--inflation must be a finite number > 0, got {text!r}")
    return value


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from learnheur.experiments.calibrate import DEFAULT_FACTORS, calibrate_inflation, save_calibration
    from learnheur.heuristics.calibration import refuse_shipped

    refuse_shipped(args.checkpoint)  # before the searches, not after
    domain = make_domain(args, args.checkpoint)  # calibrate_inflation checks the checkpoint against it
    factors = DEFAULT_FACTORS if args.factors is None else _ratio_list(args.factors, "--factors", positive=True)
    res = calibrate_inflation(
        domain,
        args.checkpoint,
        eps=args.eps,
        target_cost=args.target_cost,
        factors=factors,
        scenarios=args.scenarios,
        seed=args.seed,
        confidence=args.confidence,
        predict=args.predict,
        bound_method=args.bound,
        min_optimal=args.min_optimal,
        symmetrize=bool(args.symmetrize),
        clip=args.clip,
        device=args.device,
        progress=not args.quiet,
    )
    path = save_calibration(args.checkpoint, res)
    label = ("pred " if args.predict else "bound ") + format(args.confidence or 0, "g")
    bound = f" {label:>11}" if args.confidence else ""
    print(f"{'factor':>8} {'expanded vs h_adm':>18} {'cost/opt mean':>14}{bound} {'max':>7} {'optimal':>8}")
    for r in res["table"]:
        mark = " <-" if r["factor"] == res["factor"] else ""
        if r.get("weighted_astar"):
            mark += f" (= weighted A* on {args.clip}, w = {args.eps:g}: the model plays no part)"
        ucb = f" {r['cost_ratio_bound']:>11.4f}" if args.confidence else ""
        print(
            f"{r['factor']:>8g} {r['expanded_ratio_total']:>18.3f} {r['cost_ratio_mean']:>14.4f}{ucb} "
            f"{r['cost_ratio_max']:>7.3f} {100 * r['optimal_fraction']:>7.1f}%{mark}"
        )
    if not res["met"]:
        crit = (
            [f"the mean cost within {args.target_cost:g} x optimal"]
            if math.isfinite(args.target_cost)
            else []
        )
        if args.min_optimal is not None:
            crit.append(f"{100 * args.min_optimal:g} % optimal paths")
        print(f"no factor keeps {' and '.join(crit)}; chose the cheapest")
    print(f"factor {res['factor']:g} at eps {args.eps:g} written to {path}")
    return 0


def _plan_problems(args: argparse.Namespace, grid) -> tuple[list, str]:
    """The queries of ``learnheur plan``: ``(problems, map label)``."""
    import numpy as np

    from learnheur.data.generation import scenario_rng

    spec = args.map
    scen = args.scen
    if spec.startswith("generated:"):
        from learnheur import mapgen

        try:
            _, family, size = spec.split(":")
            shape = (int(size), int(size))
        except ValueError:
            raise CLIError(f"a generated map is generated:FAMILY:SIZE, got {spec!r}") from None
        # "random" at the grid world's 33 % (the paper's maps); the other families at their defaults
        density = 0.33 if family == "random" else 0.2
        occ = mapgen.generate(family, np.random.default_rng([args.seed, 0]), shape, density)
    else:
        path = Path(spec)
        if not path.is_file():
            raise CLIError(f"{spec}: no such map file")
        suffix = path.suffix.lower()
        if suffix == ".map":
            from learnheur_gridworld import load_movingai_map

            occ = load_movingai_map(path)
            if scen is None and Path(f"{path}.scen").is_file():
                scen = f"{path}.scen"
        elif suffix == ".npz":
            from learnheur_gridworld import load_mpd

            occ = load_mpd(path, args.mpd_split)[0][0]  # the split's first map
        elif suffix == ".npy":
            occ = np.load(path, allow_pickle=False)
        elif suffix == ".png":
            import matplotlib.image as mpimg

            img = np.asarray(mpimg.imread(path), dtype=np.float64)
            occ = (img[..., :3].mean(axis=-1) if img.ndim == 3 else img) < 0.5
        else:
            raise CLIError(f"{spec}: unknown map format {suffix!r} (.map, .npz, .png, .npy or generated:...)")
        occ = np.asarray(occ)
        if occ.ndim != 2 or occ.dtype != bool and not np.all((occ == 0) | (occ == 1)):
            raise CLIError(f"{spec}: not a 2-D occupancy map (got shape {occ.shape}, dtype {occ.dtype})")
        occ = occ.astype(bool)
    if scen is not None:
        problems = grid.problems_from_scen(scen, None if spec.startswith("generated:") else spec)
    else:
        free = np.argwhere(~occ)
        if len(free) < 2:
            raise CLIError(f"{spec}: fewer than two free cells")
        rng = scenario_rng(args.seed, 1)
        problems, base = [], None
        tries = 0
        while len(problems) < (args.queries or 32) and tries < 100 * (args.queries or 32):
            tries += 1
            i, j = rng.choice(len(free), size=2, replace=False)
            s, g = tuple(map(int, free[i])), tuple(map(int, free[j]))
            p = grid.problem(occ, s, g) if base is None else base.with_endpoints(s, g)
            base = base or p
            if grid.connected(p, s, g):
                problems.append(p)
    if args.queries is not None:
        problems = problems[: args.queries]
    return problems, spec


def _cmd_plan(args: argparse.Namespace) -> int:
    import learnheur
    from learnheur._io import write_json_atomic
    from learnheur.experiments.plan import draw_searches, plan_queries, resolve_heuristic

    if not (math.isfinite(args.eps) and args.eps >= 1):
        raise CLIError(f"--eps must be a finite number >= 1, got {args.eps}")
    if args.queries is not None and args.queries < 1:
        raise CLIError(f"--queries must be >= 1, got {args.queries}")
    grid = learnheur.make("GridWorld-v0", connectivity=args.connectivity)
    problems, label = _plan_problems(args, grid)
    if args.landmarks < 0:
        raise CLIError(f"--landmarks must be >= 0, got {args.landmarks}")
    heuristic = resolve_heuristic(args.heuristic, device=args.device, eps=args.eps)
    if not problems:
        raise CLIError(f"{args.map}: no queries")
    report, base, chosen = plan_queries(
        grid, problems, heuristic, eps=args.eps, name=args.heuristic, landmarks=args.landmarks, map_name=label
    )
    print(report.table())
    if args.json_out:
        write_json_atomic(args.json_out, report)
    if args.png:
        i = max(range(len(problems)), key=lambda k: base[k].expanded)
        draw_searches(
            problems[i],
            [("h_adm", base[i]), (f"{args.heuristic}, eps {args.eps:g}", chosen[i])],
            args.png,
            title=f"{label}: query {i}",
        )
        print(f"figure: {args.png}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from learnheur.experiments.reproduce import QUICK, ReproduceConfig, reproduce

    over: dict[str, Any] = dict(QUICK) if args.quick else {}
    over["domain"] = args.domain or "GridWorld-v0"
    over["domain_params"] = domain_overrides(args)
    make_domain(args)  # a bad domain option fails here, before any work
    for name in (
        "scenarios",
        "steps",
        "batch_size",
        "test_scenarios",
        "k_expl",
        "seed",
        "test_seed",
        "workers",
    ):
        if getattr(args, name) is not None:
            over[name] = getattr(args, name)
    if args.eps:
        over["eps"] = tuple(_ratio_list(args.eps))
    t0 = time.perf_counter()
    reproduce(args.out, ReproduceConfig(**over), device=args.device, progress=not args.quiet)
    print(f"report: {args.out}/report.md ({time.perf_counter() - t0:.0f} s)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from learnheur.data import DatasetError
    from learnheur.registry import RegistryError
    from learnheur.testing import DomainCheckError

    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("learnheur: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except (
        CLIError,
        RegistryError,
        DatasetError,
        DomainCheckError,
        ValueError,
        OSError,
        ImportError,
        FloatingPointError,
    ) as exc:
        # User errors (bad options, files, checkpoints, data; a broken plugin): one line, status 2.
        # Anything else (KeyError, AssertionError, BoundViolation, ...) is a bug in learnheur: its
        # traceback shows and the status is 1.
        if os.environ.get("LEARNHEUR_DEBUG"):
            raise
        print(f"learnheur {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
