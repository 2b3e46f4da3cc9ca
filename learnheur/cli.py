"""The ``learnheur`` command. Its verbs follow the pipeline: domains, generate (then train, evaluate).

Bad input exits with status 2 and one line naming the problem, never a traceback
(set ``LEARNHEUR_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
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
    g.add_argument("--domain", default="GridWorld-v0", help="registered domain id (default: GridWorld-v0)")
    g.add_argument("--size", type=_size, help="map size, N or HxW")
    g.add_argument("--density", type=float, help="obstacle probability of sampled maps")
    g.add_argument("--connectivity", type=int, help="4 or 8")
    g.add_argument("--diagonal-cost", type=float, help="cost of a diagonal move (8-connected)")
    g.add_argument("--map", dest="map_file", help="a MovingAI .map or MP-dataset .npz to draw problems on")
    g.add_argument("--map-split", help="train, val or test (MP .npz)")
    g.add_argument(
        "-p", "--param", dest="params", type=_param, action="append", default=[], metavar="KEY=VALUE",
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


def make_domain(args: argparse.Namespace):
    import learnheur

    return learnheur.make(args.domain, **domain_overrides(args))


def _cmd_domains(args: argparse.Namespace) -> int:
    import learnheur
    from learnheur.registry import spec

    for did in learnheur.list_domains():
        s = spec(did)
        defaults = ", ".join(f"{k}={v!r}" for k, v in s.defaults.items())
        print(f"{did:<24} {s.target}  ({defaults})" if args.verbose else did)
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from learnheur.data import generate, load_dataset
    from learnheur.explore import make_explorer

    domain = make_domain(args)
    params: dict[str, Any] = {}
    if args.explorer == "phs":
        params = {"k_expl": args.k_expl, "include_open": not args.no_open}
    elif args.k_expl is not None and args.k_expl != 4.25:
        raise CLIError(f"--k-expl applies to --explorer phs only, not {args.explorer!r}")
    explorer = make_explorer(args.explorer, **params)
    t0 = time.perf_counter()
    generate(
        domain, explorer, scenarios=args.scenarios, seed=args.seed, out=args.out,
        workers=args.workers, shard_size=args.shard_size, progress=not args.quiet,
    )
    elapsed = time.perf_counter() - t0
    summary = load_dataset(args.out).summary()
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

    parser = argparse.ArgumentParser(prog="learnheur", description="Learn eps-admissible heuristics for search.")
    parser.add_argument("--version", action="version", version=f"learnheur {learnheur.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("domains", help="list the registered domain ids")
    p.add_argument("-v", "--verbose", action="store_true", help="also show entry points and defaults")
    p.set_defaults(func=_cmd_domains)

    p = sub.add_parser("generate", help="explore sampled problems and write a dataset")
    add_domain_options(p)
    p.add_argument("--explorer", default="phs", choices=["phs", "optimal-path", "dijkstra"])
    p.add_argument("--k-expl", type=float, default=4.25, help="PHS prolongation factor (default 4.25)")
    p.add_argument("--no-open", action="store_true", help="PHS: drop OPEN nodes (upper-bound labels)")
    p.add_argument("--scenarios", type=int, default=531, help="number of problems (default 531, the paper's)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", required=True, help="dataset folder (resumed if it holds the same configuration)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores; 1: in-process)")
    p.add_argument("--shard-size", type=int, default=32, help="scenarios per shard")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_generate)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


#: Later layers (training, evaluation) add their verbs here without the core importing torch.
_EXTRA_COMMANDS: list = []


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from learnheur.data import DatasetError
    from learnheur.registry import RegistryError

    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("learnheur: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except (CLIError, RegistryError, DatasetError, ValueError, OSError, ImportError) as exc:
        if os.environ.get("LEARNHEUR_DEBUG"):
            raise
        print(f"learnheur {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
