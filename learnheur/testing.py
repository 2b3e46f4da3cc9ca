"""Conformance checks for domain plugins: run :func:`check_domain` on every domain you write.

>>> import learnheur
>>> from learnheur.testing import DomainCheckError, check_domain
>>> from learnheur_gridworld.domain import GridWorld
>>> report = check_domain(learnheur.make("GridWorld-v0", size=8), problems=2)
>>> report["states"] > 0 and report["transitions"] > report["states"]
True
>>> class Overestimating(GridWorld):  # a bound above the true cost: caught against exact Dijkstra
...     def lower_bound(self, problem, state, target):
...         return 3 * super().lower_bound(problem, state, target) + 1
>>> try:
...     check_domain(Overestimating(size=8), problems=1)
... except DomainCheckError as err:
...     print(sorted(err.failures))
['admissible lower_bound', 'consistent lower_bound', 'fast lower bounds', 'field encoder']
"""

from __future__ import annotations

import json
import math
from collections import deque
from typing import Any

import numpy as np

from learnheur.domain import Domain, Problem
from learnheur.heuristics.base import ZeroHeuristic
from learnheur.search.astar import best_first

__all__ = ["DomainCheckError", "check_domain"]


class DomainCheckError(Exception):
    """A domain broke one or more of the contracts of :class:`~learnheur.domain.Domain`.

    Its own exception (not an ``AssertionError``), so ``python -O`` and broad ``except
    AssertionError`` blocks leave it alone; ``failures`` maps each contract to what broke it."""

    def __init__(self, failures: dict[str, list[str]]):
        self.failures = failures
        lines = []
        for contract, found in failures.items():
            lines.append(f"{contract}: {len(found)} violation(s), e.g.")
            lines.extend(f"  - {msg}" for msg in found[:3])
        super().__init__("the domain breaks its contracts:\n" + "\n".join(lines))


def _same(a: Problem, b: Problem, key) -> bool:
    if key(a.start) != key(b.start) or key(a.goal) != key(b.goal) or set(a.context) != set(b.context):
        return False
    return all(np.array_equal(np.asarray(a.context[k]), np.asarray(b.context[k])) for k in a.context)


def check_domain(
    domain: Domain,
    *,
    problems: int = 5,
    max_states: int = 3000,
    seed: int = 0,
    tol: float = 1e-9,
) -> dict[str, Any]:
    """Check the :class:`~learnheur.domain.Domain` contracts on sampled problems.

    Checks that sampling is deterministic for a seed and yields a reachable goal; that costs are
    finite and positive; that predecessors invert successors (both ways, same costs); that
    ``lower_bound`` never exceeds the exact cost-to-go (by backward Dijkstra over up to ``max_states``
    states) and, if the domain declares it, is consistent in both directions; that the fast forms
    ``lower_bound_to``/``lower_bound_from`` agree with ``lower_bound``; that keys are hashable
    and state arrays round-trip; that ``params()`` is JSON and rebuilds the domain; and that the
    encoder, if any, gives finite arrays of a fixed shape; and that the field encoder, if any
    (map-shaped models), gives ``(1, C, H, W)`` inputs with its declared channels and a ``lower_bound_fields``
    that equals ``lower_bound`` at every state's ``field_index``, and a ``base_fields`` at least as large
    that never exceeds the exact cost-to-go. The bounds are checked again for one more goal per
    problem, a state near the sampled endpoints that the sampler would not draw (a goal in motion on
    the double integrator), where ``validate_state`` accepts it as a goal.

    Returns a small report (counts of what was checked); raises :class:`DomainCheckError` listing every
    violation found.
    """
    failures: dict[str, list[str]] = {}
    key = domain.key
    checked = {"problems": 0, "states": 0, "transitions": 0}

    def fail(contract: str, msg: str) -> None:
        failures.setdefault(contract, []).append(msg)

    try:
        json.dumps(domain.params())
    except (TypeError, ValueError) as exc:
        fail("params", f"params() is not JSON-serialisable: {exc}")
    if domain.id is not None:
        import learnheur

        try:
            if learnheur.make(domain.id, **domain.params()).params() != domain.params():
                fail("params", "make(id, **params()) builds a domain with other params()")
        except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
            fail("params", f"make({domain.id!r}, **params()) failed: {exc}")

    encoder_shape = None
    for n in range(problems):
        p = domain.sample_problem(np.random.default_rng([seed, n]))
        again = domain.sample_problem(np.random.default_rng([seed, n]))
        if not _same(p, again, key):
            fail(
                "deterministic sampling",
                f"problem {n}: sample_problem is not deterministic for a seeded generator",
            )
        try:
            domain.validate_state(p, p.start, role="start")
            domain.validate_state(p, p.goal, role="goal")
        except ValueError as exc:
            fail("valid endpoints", f"problem {n}: sampled endpoint is invalid: {exc}")
            continue
        checked["problems"] += 1

        to_goal = domain.lower_bound_to(p, p.goal)
        from_start = domain.lower_bound_from(p, p.start)

        # Local contracts on a breadth-first neighbourhood of the start and of the goal.
        seen: dict[Any, Any] = {}
        frontier = deque([p.start, p.goal])
        while frontier and len(seen) < max_states:
            s = frontier.popleft()
            ks = key(s)
            if ks in seen:
                continue
            try:
                hash(ks)
            except TypeError:
                fail("hashable keys", f"problem {n}: key({s!r}) is not hashable")
                break
            seen[ks] = s
            checked["states"] += 1
            fast = (to_goal(s), from_start(s))
            slow = (domain.lower_bound(p, s, p.goal), domain.lower_bound(p, p.start, s))
            if any(abs(a - b) > tol * (1 + abs(b)) for a, b in zip(fast, slow)):
                fail(
                    "fast lower bounds",
                    f"problem {n}: lower_bound_to/from give {fast} at {s!r}, lower_bound gives {slow}",
                )
            succ = list(domain.successors(p, s))
            pred = list(domain.predecessors(p, s))
            for label, trans, inverse in (
                ("successor", succ, domain.predecessors),
                ("predecessor", pred, domain.successors),
            ):
                for t, c in trans:
                    checked["transitions"] += 1
                    if not (isinstance(c, (int, float, np.floating)) and math.isfinite(c) and c > 0):
                        fail(
                            "positive costs",
                            f"problem {n}: {label} {t!r} of {s!r} has cost {c!r}; costs must be finite and > 0",
                        )
                        continue
                    back = [cc for u, cc in inverse(p, t) if key(u) == ks]
                    if not any(abs(cc - c) <= tol * (1 + c) for cc in back):
                        other = "predecessors" if label == "successor" else "successors"
                        fail(
                            "predecessors invert successors",
                            f"problem {n}: {s!r} -> {label} {t!r} (cost {c}) has no match in {other}({t!r}): {back}",
                        )
                    # Consistency matters on every edge a search follows after its root: the root is
                    # expanded first whatever its own value, so an edge leaving the start (forward)
                    # or the goal (backward) carries no condition.
                    at_root = key(s) == (key(p.start) if label == "successor" else key(p.goal))
                    if domain.specs.consistent_lower_bound and not at_root:
                        if label == "successor":
                            lhs, rhs = domain.lower_bound(p, s, p.goal), c + domain.lower_bound(p, t, p.goal)
                        else:
                            lhs, rhs = (
                                domain.lower_bound(p, p.start, s),
                                domain.lower_bound(p, p.start, t) + c,
                            )
                        if lhs > rhs + tol * (1 + abs(rhs)):
                            fail(
                                "consistent lower_bound",
                                f"problem {n}: lower_bound is declared consistent but {lhs} > {rhs} across {s!r} and {t!r}",
                            )
                    if key(t) not in seen:
                        frontier.append(t)

        # Exact cost-to-go of the states nearest the goal: Dijkstra over predecessors.
        exact = best_first(
            domain, p, ZeroHeuristic(), direction="backward", prolong=math.inf, max_expansions=max_states
        )
        if exact.status != "found" and exact.status != "node_limit":
            fail("reachable goal", f"problem {n}: goal {p.goal!r} is not reachable from start {p.start!r}")
        elif exact.status == "node_limit" and exact.closed_at_target is None:
            forward = best_first(domain, p, None, max_expansions=50 * max_states)
            if forward.status == "unreachable":
                fail(
                    "reachable goal", f"problem {n}: goal {p.goal!r} is not reachable from start {p.start!r}"
                )
        _check_admissible(domain, p, exact, f"problem {n}", tol, fail)

        states = list(seen.values())[:64]
        try:
            arr = domain.states_to_array(states)
            if arr.shape != (len(states), domain.specs.state_dim):
                fail(
                    "state arrays",
                    f"states_to_array gives shape {arr.shape}, expected {(len(states), domain.specs.state_dim)}",
                )
            elif [key(s) for s in domain.array_to_states(arr)] != [key(s) for s in states]:
                fail("state arrays", "array_to_states(states_to_array(states)) does not give the states back")
        except Exception as exc:  # noqa: BLE001
            fail("state arrays", f"states_to_array/array_to_states failed: {exc}")
        try:
            x = domain.encode(p, states[:8])
        except NotImplementedError:
            x = None
        if x is not None:
            x = np.asarray(x)
            if x.shape[0] != len(states[:8]) or not np.all(np.isfinite(x)):
                fail(
                    "encoder",
                    f"encode gives shape {x.shape} or non-finite values for {len(states[:8])} states",
                )
            elif encoder_shape is not None and x.shape[1:] != encoder_shape:
                fail("encoder", f"encode's per-state shape changed from {encoder_shape} to {x.shape[1:]}")
            encoder_shape = x.shape[1:]
        exact_states = [(exact.states[k], exact.g[k]) for k in exact.closed]
        _check_fields(domain, p, states, n, tol, fail, exact_states)
        _check_other_goal(domain, p, list(seen.values()), n, tol, max_states, fail, seed)
    if failures:
        raise DomainCheckError(failures)
    return checked


def _check_admissible(domain: Domain, p: Problem, exact, where: str, tol: float, fail) -> None:
    """``lower_bound`` to ``p.goal`` is a finite number >= 0 at no more than the exact cost-to-go of
    every state ``exact`` (a backward exhaustive search from ``p.goal``) closed."""
    for k in exact.closed:
        s = exact.states[k]
        h = domain.lower_bound(p, s, p.goal)
        if not (isinstance(h, (int, float, np.floating)) and math.isfinite(h) and h >= 0):
            fail(
                "admissible lower_bound",
                f"{where}: lower_bound({s!r}, goal) = {h!r} is not a finite number >= 0",
            )
        elif h > exact.g[k] + tol * (1 + exact.g[k]):
            fail(
                "admissible lower_bound",
                f"{where}: lower_bound({s!r}, goal) = {h} exceeds the exact cost-to-go {exact.g[k]}",
            )


def _check_other_goal(
    domain: Domain, p: Problem, near: list, n: int, tol: float, max_states: int, fail, seed
) -> None:
    """The bounds hold for goals the sampler does not draw: a state near the sampled endpoints taken as
    the goal (on the double integrator, a goal in motion). Skipped where the domain refuses it."""
    key = domain.key
    others = [s for s in near if key(s) != key(p.start) and key(s) != key(p.goal)]
    if not others:
        return
    goal = others[int(np.random.default_rng([seed, n, 7]).integers(len(others)))]
    try:
        domain.validate_state(p, goal, role="goal")
    except ValueError:
        return
    q = p.with_endpoints(p.start, goal)
    exact = best_first(
        domain, q, ZeroHeuristic(), direction="backward", prolong=math.inf, max_expansions=max_states
    )
    _check_admissible(domain, q, exact, f"problem {n} with goal {goal!r}", tol, fail)
    states = [exact.states[k] for k in exact.closed]
    _check_fields(domain, q, states, n, tol, fail, [(s, exact.g[k]) for s, k in zip(states, exact.closed)])


def _check_fields(
    domain: Domain, p: Problem, states: list, n: int, tol: float, fail, exact: list | None = None
) -> None:
    """The field-encoder contract on one problem (skipped when the domain defines no field encoder)."""
    try:
        info = domain.field_encoder_info()
    except NotImplementedError:
        return
    try:
        ctx = {k: np.asarray(v)[None] for k, v in p.context.items()}
        goal = domain.states_to_array([p.goal])
        x = np.asarray(domain.encode_fields(ctx, goal))
        lb = np.asarray(domain.lower_bound_fields(ctx, goal))
        array = domain.states_to_array(states)
        slot, r, c = domain.field_index(array)
    except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
        fail("field encoder", f"problem {n}: the field hooks failed: {type(exc).__name__}: {exc}")
        return
    inside = np.asarray(slot) >= 0  # slot -1: a state the field does not hold (cost-to-go 0)
    for i in np.flatnonzero(~inside):
        if domain.lower_bound(p, states[i], p.goal) != 0:
            fail(
                "field encoder",
                f"problem {n}: field_index puts {states[i]!r} outside the field (slot -1), but its "
                "lower bound to the goal is not 0",
            )
            return
    if lb.ndim == 4 and not _positions_agree(domain, array, slot, r, c, lb, info, states, n, fail):
        return
    states = [s for s, keep in zip(states, inside) if keep]
    slot, r, c = slot[inside], r[inside], c[inside]
    if x.ndim != 4 or x.shape[:2] != (1, len(info["channels"])) or not np.all(np.isfinite(x)):
        fail(
            "field encoder",
            f"problem {n}: encode_fields gives shape {x.shape} (expected (1, {len(info['channels'])}, H, W)) "
            "or non-finite values",
        )
        return
    if lb.shape != (1, int(info["values_per_cell"])) + x.shape[2:]:
        fail("field encoder", f"problem {n}: lower_bound_fields gives shape {lb.shape}, inputs {x.shape}")
        return
    got = lb[0, slot, r, c]
    want = np.array([domain.lower_bound(p, s, p.goal) for s in states])
    bad = np.flatnonzero(np.abs(got - want) > 1e-5 * (1 + np.abs(want)) + tol)
    if len(bad):
        i = int(bad[0])
        fail(
            "field encoder",
            f"problem {n}: lower_bound_fields gives {got[i]} at {states[i]!r} (field_index "
            f"{(int(slot[i]), int(r[i]), int(c[i]))}), lower_bound gives {want[i]}",
        )
    _check_base(domain, ctx, goal, lb, n, tol, fail, exact or [])
    if domain.specs.field_symmetry == "d4":
        _check_d4(domain, ctx, goal, x, lb, n, fail)
    elif domain.specs.field_symmetry == "mirror":
        _check_mirror(domain, ctx, goal, x, lb, n, fail)


def _positions_agree(domain, array, slot, r, c, lb, info, states, n: int, fail) -> bool:
    """``field_positions`` (a domain's override, or the default) against ``field_index``'s slot,
    row and column combined, for every state (goal states in the outside slot)."""
    from learnheur.search.compiled import flat_positions

    shape = (int(info["values_per_cell"]), *lb.shape[2:])
    try:
        pos = np.asarray(domain.field_positions(array, shape))
    except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
        fail("field encoder", f"problem {n}: field_positions failed: {type(exc).__name__}: {exc}")
        return False
    want_pos = flat_positions(slot, r, c, shape)
    if pos.shape != want_pos.shape or not np.array_equal(pos, want_pos):
        i = int(np.flatnonzero(pos != want_pos)[0]) if pos.shape == want_pos.shape else 0
        fail(
            "field encoder",
            f"problem {n}: field_positions gives {pos[i] if pos.shape == want_pos.shape else pos.shape} for "
            f"{states[i]!r}, field_index's slot, row and column give {want_pos[i]} in a field of shape {shape}",
        )
        return False
    return True


def _check_mirror(domain: Domain, ctx: dict, goal: np.ndarray, x, lb, n: int, fail) -> None:
    """``field_symmetry="mirror"``: the encoders of the mirrored context are the mirrored encodings."""
    try:
        mctx = domain.mirror_context(ctx)
        mx, mlb = (
            np.asarray(domain.encode_fields(mctx, goal)),
            np.asarray(domain.lower_bound_fields(mctx, goal)),
        )
        want_x, want_lb = (
            np.asarray(domain.mirror_fields(x, "input")),
            np.asarray(domain.mirror_fields(lb, "field")),
        )
    except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
        fail("field symmetry", f"problem {n}: the mirror hooks failed: {type(exc).__name__}: {exc}")
        return
    if not (np.allclose(mx, want_x, atol=1e-6) and np.allclose(mlb, want_lb, atol=1e-5)):
        fail(
            "field symmetry",
            f"problem {n}: specs.field_symmetry='mirror', but encode_fields or lower_bound_fields of the "
            "mirrored context is not the mirrored field",
        )


def _check_d4(
    domain: Domain, ctx: dict, goal: np.ndarray, x: np.ndarray, lb: np.ndarray, n: int, fail
) -> None:
    """``field_symmetry="d4"``: the field encoders commute with the map's 8 rotations and reflections."""
    from learnheur.domain import D4, d4_transform

    def turn(a: np.ndarray, e: int, kind: str = "image") -> np.ndarray:
        a = np.asarray(a)
        return np.ascontiguousarray(d4_transform(a, e) if kind == "image" else domain.turn_fields(a, e, kind))

    hw = x.shape[2:]
    mark = np.zeros_like(lb, dtype=np.float32)
    slot = domain.field_index(goal)
    mark[(0, *slot)] = 1.0  # the goal's state, turned with the map
    for e in range(1, len(D4)):
        turned = turn(mark, e, "field")
        moved, *cell = np.unravel_index(int(np.argmax(turned)), turned.shape[1:])
        if moved != int(slot[0][0]):
            continue  # a goal whose own slot turns (a moving goal): no hook turns a state itself
        g = goal.copy()
        g[0, :2] = cell
        tctx = {k: turn(v, e) if np.ndim(v) >= 3 and np.shape(v)[-2:] == hw else v for k, v in ctx.items()}
        try:
            tx = np.asarray(domain.encode_fields(tctx, g))
            tlb = np.asarray(domain.lower_bound_fields(tctx, g))
        except Exception as exc:  # noqa: BLE001
            fail("field symmetry", f"problem {n}: the field hooks failed on a turned map: {exc}")
            return
        k, mirror = D4[e]
        what = f"{k} quarter turn(s)" + (" and a mirror" if mirror else "")
        if not np.allclose(tx, turn(x, e, "input"), atol=1e-6) or not np.allclose(
            tlb, turn(lb, e, "field"), atol=1e-5
        ):
            fail(
                "field symmetry",
                f"problem {n}: specs.field_symmetry='d4', but encode_fields or lower_bound_fields of the "
                f"map turned by {what} is not the turned field",
            )
            return


def _check_base(domain: Domain, ctx, goal, lb: np.ndarray, n: int, tol: float, fail, exact: list) -> None:
    """``base_fields``: the shape of ``lower_bound_fields``, never below it, never above the exact cost."""
    try:
        base = np.asarray(domain.base_fields(ctx, goal), dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
        fail("field base", f"problem {n}: base_fields failed: {type(exc).__name__}: {exc}")
        return
    if base.shape != lb.shape or np.isnan(base).any():
        fail(
            "field base",
            f"problem {n}: base_fields gives shape {base.shape} or NaN, lower_bound_fields {lb.shape}",
        )
        return
    try:
        both = domain.field_inputs(ctx, goal)
        same = np.allclose(both[0], domain.encode_fields(ctx, goal)) and np.allclose(both[1], base)
    except Exception as exc:  # noqa: BLE001 - any failure here is a contract violation
        fail("field base", f"problem {n}: field_inputs failed: {type(exc).__name__}: {exc}")
        return
    if not same:
        fail("field base", f"problem {n}: field_inputs differs from (encode_fields, base_fields)")
    if not exact:
        return
    slot, r, c = domain.field_index(domain.states_to_array([s for s, _ in exact]))
    inside = np.asarray(slot) >= 0  # states outside the field (slot -1) have no base to check
    exact = [e for e, keep in zip(exact, inside) if keep]
    states = [s for s, _ in exact]
    slot, r, c = slot[inside], r[inside], c[inside]
    lo, got = lb[0, slot, r, c], base[0, slot, r, c]
    g = np.array([v for _, v in exact], dtype=np.float64)
    slack = 1e-5 + tol  # the fields are float32
    for what, bad in (
        ("is below lower_bound_fields", got < lo - slack * (1 + np.abs(lo))),
        ("exceeds the exact cost-to-go", got > g + slack * (1 + g)),
    ):
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            fail(
                "field base",
                f"problem {n}: base_fields {what} at {states[i]!r}: {got[i]} (h_adm {lo[i]}, exact {g[i]})",
            )
