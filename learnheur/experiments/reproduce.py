"""The paper's experiment end to end: datasets, two trained CNNs, evaluation, report and figures.

``learnheur reproduce --out DIR`` runs, with the paper's defaults:

1. D_VAN (optimal-path nodes) and D_PHS (backward PHS, ``k_expl = 4.25``: about 10x the data) from
   the same 531 scenarios (``DIR/data/van``, ``DIR/data/phs``);
2. one ``paper-cnn`` trained on each for 4096 steps of 1024 (``DIR/runs/van``, ``DIR/runs/phs``);
3. A* on 100 fresh scenarios with ``h_adm``, both CNNs and the exact oracle, each clipped to
   ``[h_adm, eps * h_adm]`` for eps in 1, 1.5, ..., 3.5 (``DIR/results.json``);
4. ``DIR/report.md`` with the tables and a plain verdict on each of the paper's claims, and PNG figures.

Every stage resumes: run the same command again after an interruption.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from learnheur._io import read_json, write_json_atomic
from learnheur.data import generate
from learnheur.data.generation import scenario_rng
from learnheur.experiments.calibrate import DEFAULT_CONFIDENCE, calibrate_inflation, save_calibration
from learnheur.experiments.evaluate import evaluate
from learnheur.explore import BackwardPHS, OptimalPath
from learnheur.explore.explorers import DEFAULT_K_EXPL
from learnheur.heuristics.base import AdmissibleHeuristic, BoundedHeuristic
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models.training import TrainConfig, train
from learnheur.registry import make
from learnheur.search.astar import astar

__all__ = ["QUICK", "ReproduceConfig", "reproduce"]


@dataclasses.dataclass
class ReproduceConfig:
    """The experiment's knobs; the defaults are the paper's."""

    domain: str = "GridWorld-v0"
    domain_params: dict = dataclasses.field(default_factory=dict)
    scenarios: int = 531
    seed: int = 1
    k_expl: float = DEFAULT_K_EXPL
    model: str = "paper-cnn"
    steps: int = 4096
    batch_size: int = 1024
    lr: float = 1e-3
    loss_a: float = -2.5
    train_seed: int = 0
    test_scenarios: int = 100
    test_seed: int = 1000
    eps: tuple = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)
    workers: int | None = None
    #: learnheur's own map-shaped model, trained on D_PHS as a third learned row (``None``: skip it).
    field_model: str | None = "field-cnn"
    field_steps: int = 1000
    field_batch_size: int = 32
    #: Held-out scenarios (seed ``calibration_seed``) on which h_FIELD's inflation factor is chosen
    #: (``learnheur calibrate``; 0: no calibrated row).
    calibration_scenarios: int = 100
    calibration_seed: int = 2000
    #: The factor must keep this one-sided upper confidence bound of the mean cost within 1.01 x
    #: optimal (``None``: the mean itself), as ``learnheur calibrate`` and training do by default.
    calibration_confidence: float | None = DEFAULT_CONFIDENCE


#: ``--quick``: the same pipeline at a small scale (a few minutes on 2 CPU cores).
QUICK = dict(
    scenarios=64,
    steps=120,
    batch_size=256,
    test_scenarios=20,
    eps=(1.0, 1.5, 2.0, 3.0),
    field_steps=100,
    calibration_scenarios=20,
)


def _mid(eps) -> float:
    """The eps the report's verdicts read: 2 when evaluated, else the largest."""
    eps = [float(e) for e in eps]
    return 2.0 if 2.0 in eps else max(eps)


def _row(rows, name, eps):
    return next(r for r in rows if r["heuristic"] == name and r["eps"] == eps)


def reproduce(
    out: str | Path, config: ReproduceConfig | None = None, *, device: str = "cpu", progress: bool = True
) -> dict[str, Any]:
    """Run the experiment into ``out``; returns the contents of ``out/results.json``."""
    cfg = config or ReproduceConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg_json = json.loads(json.dumps(dataclasses.asdict(cfg)))
    cfg_file = out / "config.json"
    # Options added after an experiment began take their defaults: such an experiment resumes.
    defaults = json.loads(json.dumps(dataclasses.asdict(ReproduceConfig())))
    if cfg_file.exists() and {**defaults, **read_json(cfg_file)} != cfg_json:
        raise ValueError(
            f"{out} holds an experiment with another configuration ({cfg_file}); use another --out"
        )
    write_json_atomic(cfg_file, cfg_json)
    domain = make(cfg.domain, **cfg.domain_params)
    timings: dict[str, float] = {}

    explorers = {"van": OptimalPath(), "phs": BackwardPHS(k_expl=cfg.k_expl)}
    sizes = {}
    for name, explorer in explorers.items():
        t0 = time.perf_counter()
        m = generate(
            domain,
            explorer,
            scenarios=cfg.scenarios,
            seed=cfg.seed,
            out=out / "data" / name,
            workers=cfg.workers,
            progress=progress,
        )
        timings[f"generate_{name}_s"] = round(time.perf_counter() - t0, 2)
        sizes[name] = {"samples": m["samples"], "exact_samples": m["exact_samples"]}

    tcfg = TrainConfig(
        preset="paper",  # the paper's training, for the map-shaped row too (constant rate, no extras)
        lr_schedule="constant",
        model_params={},
        model=cfg.model,
        steps=cfg.steps,
        batch_size=cfg.batch_size,
        lr=cfg.lr,
        loss_a=cfg.loss_a,
        seed=cfg.train_seed,
        eval_every=max(1, min(64, cfg.steps // 16)),
    )
    # One run per dataset, plus learnheur's map-shaped model on D_PHS: (run, dataset, configuration).
    runs = [(name, name, tcfg) for name in explorers]
    if cfg.field_model is not None:
        fcfg = dataclasses.replace(
            tcfg,
            model=cfg.field_model,
            steps=cfg.field_steps,
            batch_size=cfg.field_batch_size,
            eval_every=max(1, min(100, cfg.field_steps // 10)),
        )
        runs.append(("field", "phs", fcfg))
    summaries = {}
    heuristics = {}
    for name, data, run_cfg in runs:
        summaries[name] = train(
            out / "data" / data, out / "runs" / name, run_cfg, device=device, progress=progress
        )
        timings[f"train_{name}_s"] = summaries[name]["train_seconds"]
        label = f"h_{name.upper()}"
        heuristics[label] = LearnedHeuristic(out / "runs" / name, device=device, name=label)
    calibration = None
    if cfg.field_model is not None and cfg.calibration_scenarios > 0:
        t0 = time.perf_counter()
        calibration = calibrate_inflation(
            domain,
            out / "runs" / "field",
            eps=_mid(cfg.eps),
            scenarios=cfg.calibration_scenarios,
            seed=cfg.calibration_seed,
            confidence=cfg.calibration_confidence,
            device=device,
            progress=progress,
        )
        save_calibration(out / "runs" / "field", calibration)
        timings["calibrate_field_s"] = round(time.perf_counter() - t0, 2)
        heuristics["h_FIELD_CAL"] = LearnedHeuristic(
            out / "runs" / "field", device=device, name="h_FIELD_CAL", inflation="calibrated"
        )
    t0 = time.perf_counter()
    res = evaluate(
        domain, heuristics, scenarios=cfg.test_scenarios, seed=cfg.test_seed, eps=cfg.eps, progress=progress
    )
    timings["evaluate_s"] = round(time.perf_counter() - t0, 2)
    results = {
        "config": cfg_json,
        "datasets": sizes,
        "training": summaries,
        "calibration": calibration,
        "timings": timings,
        **res,
    }
    write_json_atomic(out / "results.json", results)
    figures = _figures(out, domain, cfg, results, heuristics)
    (out / "report.md").write_text(_report(cfg, results, figures))
    return results


def _figures(out: Path, domain, cfg: ReproduceConfig, results: dict, heuristics) -> list[str]:
    from learnheur.experiments import plots

    made = []
    runs = {name: out / "runs" / name for name in ("van", "phs")}
    constant = {n: results["training"][n]["constant_baseline"]["test_loss"] for n in runs}
    plots.plot_losses(
        {"D_VAN": runs["van"], "D_PHS": runs["phs"]},
        out / "loss.png",
        {"D_VAN": constant["van"], "D_PHS": constant["phs"]},
    )
    plots.plot_metric_vs_eps(
        results["rows"], "cost_ratio_mean", "path cost / optimal (mean)", out / "path_length.png"
    )
    plots.plot_metric_vs_eps(
        results["rows"], "expanded_mean", "expanded nodes (mean)", out / "explored_nodes.png"
    )
    made += ["loss.png", "path_length.png", "explored_nodes.png"]
    if domain.specs.map_shaped:
        # The test scenario where h_adm works hardest makes the clearest picture.
        hardest = int(
            max(
                range(len(results["per_scenario"]["h_adm"]["expanded"])),
                key=results["per_scenario"]["h_adm"]["expanded"].__getitem__,
            )
        )
        p = domain.sample_problem(scenario_rng(cfg.test_seed, hardest))
        eps_show = 2.0 if 2.0 in cfg.eps else max(cfg.eps)
        left = astar(domain, p, AdmissibleHeuristic())
        right = astar(domain, p, BoundedHeuristic(heuristics["h_PHS"], eps_show))
        plots.plot_search_pair(
            p.context["occupancy"],
            p.start,
            p.goal,
            ("h_adm", left),
            (f"h_PHS, eps={eps_show:g}", right),
            out / "example_search.png",
        )
        q = domain.sample_problem(scenario_rng(cfg.seed, 0))
        van = OptimalPath().explore(domain, q)
        phs = BackwardPHS(cfg.k_expl).explore(domain, q)
        plots.plot_explored(
            q.context["occupancy"],
            q.start,
            q.goal,
            ("vanilla (optimal path)", van.states),
            (f"PHS, k_expl={cfg.k_expl:g}", phs.states),
            out / "exploration.png",
        )
        made += ["example_search.png", "exploration.png"]
    return made


def _fmt(x: float, nd: int = 3) -> str:
    return f"{x:.{nd}f}"


def _report(cfg: ReproduceConfig, results: dict, figures: list[str]) -> str:
    rows = results["rows"]
    sizes = results["datasets"]
    tr = results["training"]
    t = results["timings"]
    eps = [float(e) for e in cfg.eps]
    top = max(eps)
    mid = _mid(eps)
    lines = ["# The paper's experiment, reproduced", ""]
    lines += [f"Configuration: `{json.dumps(results['config'])}`", ""]
    lines += [
        "## Datasets (same scenarios)",
        "",
        "| dataset | samples | exact | generation s |",
        "|---|---|---|---|",
    ]
    for n in ("van", "phs"):
        lines.append(
            f"| D_{n.upper()} | {sizes[n]['samples']:,} | {sizes[n]['exact_samples']:,} | {t[f'generate_{n}_s']} |"
        )
    ratio = sizes["phs"]["samples"] / max(sizes["van"]["samples"], 1)
    lines += ["", f"|D_PHS| / |D_VAN| = {ratio:.2f} (paper: 122,449 / 12,007 = 10.2).", ""]

    lines += [
        "## Training",
        "",
        "| model | steps | seconds | final train loss | final test loss | best-constant test loss | test MAE | test over-estimates |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in [m for m in ("van", "phs", "field") if m in tr]:
        f = tr[n]["final"]
        lines.append(
            f"| h_{n.upper()} | {tr[n]['steps']} | {tr[n]['train_seconds']} | {_fmt(f.get('train_loss', float('nan')), 2)} | "
            f"{_fmt(f.get('test_loss', float('nan')), 2)} | {_fmt(tr[n]['constant_baseline']['test_loss'] or float('nan'), 2)} | "
            f"{_fmt(f.get('test_mae', float('nan')), 2)} | {_fmt(100 * f.get('test_overestimate_rate', float('nan')), 1)} % |"
        )
    lines += [
        "",
        "Test loss is on held-out scenarios of the model's own dataset (10 % of scenarios). "
        "The best constant is the single value with the least loss on the training targets.",
        "",
    ]

    lines += [
        f"## Search on {results['meta']['scenarios']} fresh scenarios (seed {cfg.test_seed})",
        "",
        "| heuristic | eps | expanded (mean) | median | total | vs h_adm (total) | vs h_adm (mean of ratios) | cost/opt mean | max | % optimal | Neural A* Exp | Hmean | search s | heuristic s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['heuristic']} | {r['eps']:g} | {r['expanded_mean']:.1f} | {r['expanded_median']:.0f} | {r['expanded_total']} | "
            f"{r['expanded_ratio_total']:.3f} | {r['expanded_ratio_mean']:.3f} | {r['cost_ratio_mean']:.4f} | {r['cost_ratio_max']:.3f} | "
            f"{100 * r['optimal_fraction']:.0f} | {r['neural_astar_exp']:.1f} | {r['neural_astar_hmean']:.1f} | "
            f"{r['time_search_s']:.3f} | {r['time_heuristic_s']:.3f} |"
        )
    lines += [
        "",
        "Every search was checked against the eps bound (none exceeded it), and at eps = 1 every heuristic "
        "expanded exactly what h_adm expands.",
        "",
    ]

    phs_mid, van_mid, orc_mid = (_row(rows, n, mid) for n in ("h_PHS", "h_VAN", "oracle"))
    phs_top, van_top = _row(rows, "h_PHS", top), _row(rows, "h_VAN", top)
    gap = {
        n: tr[n]["final"].get("test_loss", float("nan")) - tr[n]["final"].get("train_loss", float("nan"))
        for n in ("van", "phs")
    }
    beats_const = {
        n: tr[n]["final"].get("test_loss", float("inf"))
        < (tr[n]["constant_baseline"]["test_loss"] or float("inf"))
        for n in ("van", "phs")
    }

    def verdict(ok: bool) -> str:
        return "**supported**" if ok else "**not supported**"

    lines += ["## The paper's claims against this run", ""]
    lines.append(
        f"1. *PHS extracts about 10x more data from the same scenarios*: {verdict(ratio >= 8)} ({ratio:.1f}x)."
    )
    lines.append(
        f"2. *Training on D_PHS generalises better than on D_VAN (smaller train/test gap)*: "
        f"{verdict(gap['phs'] < gap['van'])} (test - train loss: D_PHS {gap['phs']:.2f}, D_VAN {gap['van']:.2f}; "
        f"models beat the best constant on held-out data: h_PHS {beats_const['phs']}, h_VAN {beats_const['van']})."
    )
    lines.append(
        f"3. *h_PHS expands fewer nodes than h_adm*: {verdict(phs_mid['expanded_ratio_total'] < 1)} at eps = {mid:g} "
        f"({phs_mid['expanded_ratio_total']:.3f} of h_adm's total; h_VAN {van_mid['expanded_ratio_total']:.3f}; "
        f"the clipped oracle, the physical limit, {orc_mid['expanded_ratio_total']:.3f})."
    )
    lines.append(
        f"4. *Path length barely grows with eps, h_PHS as good as h_adm, h_VAN slightly worse*: "
        f"{verdict(phs_top['cost_ratio_mean'] <= 1.01 and phs_top['cost_ratio_mean'] <= van_top['cost_ratio_mean'] + 1e-9)} "
        f"at eps = {top:g} (mean cost / optimal: h_PHS {phs_top['cost_ratio_mean']:.4f}, h_VAN {van_top['cost_ratio_mean']:.4f})."
    )
    lines.append(
        f"5. *h_PHS is better than h_VAN as a heuristic*: {verdict(phs_mid['expanded_total'] < van_mid['expanded_total'])} "
        f"at eps = {mid:g} ({phs_mid['expanded_total']} vs {van_mid['expanded_total']} expansions)."
    )
    if "field" in tr:
        fld = _row(rows, "h_FIELD", mid)
        lines.append(
            f"6. *(learnheur's map-shaped model, not in the paper)* h_FIELD, trained on D_PHS for "
            f"{tr['field']['steps']} steps ({tr['field']['train_seconds']} s): {fld['expanded_ratio_total']:.3f} of "
            f"h_adm's expansions at eps = {mid:g}, mean cost / optimal {fld['cost_ratio_mean']:.4f}."
        )
    cal = results.get("calibration")
    if cal:
        fc = _row(rows, "h_FIELD_CAL", mid)
        lines.append(
            f"7. *(learnheur)* h_FIELD_CAL, the same model inflated by {cal['factor']:g} (the factor with the fewest "
            f"expansions and mean cost within {cal['target_cost']:g} x optimal on {cal['scenarios']} held-out "
            f"scenarios, seed {cal['seed']}"
            + (f", {100 * cal['confidence']:g} % upper confidence bound" if cal.get("confidence") else "")
            + f"; target {'met' if cal['met'] else 'not met'} there): "
            f"{fc['expanded_ratio_total']:.3f} of h_adm's expansions at eps = {mid:g}, mean cost / optimal "
            f"{fc['cost_ratio_mean']:.4f} on the test scenarios."
        )
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    lines += ["", f"Wall-clock: {json.dumps(t)}", ""]
    return "\n".join(lines) + "\n"
