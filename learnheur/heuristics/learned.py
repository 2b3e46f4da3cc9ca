"""Heuristics from trained models (needs torch) and the exact oracle.

Both evaluate states in batches and cache by state: never one forward pass per node.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from learnheur._cache import CACHED_GOALS, LRU, per_goal
from learnheur.domain import D4, Domain, Problem, State, require_d4
from learnheur.heuristics.base import (
    AdmissibleHeuristic,
    BatchFn,
    Heuristic,
    NonFiniteHeuristicError,
    ZeroHeuristic,
    with_scalar,
)

__all__ = ["FieldBaseBound", "LearnedHeuristic", "OracleHeuristic"]


#: What a learned heuristic's values are clipped to by :class:`~learnheur.heuristics.BoundedHeuristic`:
#: ``[h_adm, eps h_adm]``, or ``[base, eps base]`` with the bound a map-shaped model builds on.
CLIPS = ("h_adm", "base")

#: Maps larger than this (cells) are symmetrised one turn at a time rather than in one batch of 8.
_SYMMETRIZE_BATCH_CELLS = 128 * 128
#: A window's box is grown outward to multiples of this many cells (a U-Net's stride, and shared
#: passes for nearby queries).
_WINDOW_STEP = 16


class LearnedHeuristic(Heuristic):
    """The cost-to-go a trained model predicts: no guarantee alone, so :func:`learnheur.astar` takes it
    only with ``eps`` (``astar(domain, problem, h, eps=2)``, or ``h.bounded(2)``), which clips it to
    ``[h_adm, eps * h_adm]`` and keeps every path within ``eps`` times the optimum.

    A per-state model (``paper-cnn``) is evaluated on batches of states; a map-shaped model
    (``field-cnn``) once per context and goal, its field then read by lookup (``precompute`` does not
    apply to it: the field is always whole).

    Parameters
    ----------
    checkpoint
        A run folder or checkpoint file from ``learnheur train``, or ``"pretrained:NAME"`` (a model
        shipped with learnheur, with what its training recorded; see :mod:`learnheur.pretrained`).
    precompute
        ``True``: evaluate every state of the problem (a map's free cells) in batches of ``batch_size``
        once, and answer the search from that field (the compiled engine reads it directly).
        ``False``: evaluate the new states of each expansion in one batch, cached by state.
        ``None`` (default): the field when the problem has at most ``field_limit`` states, else
        per-expansion batches (a search touches a small part of a large state space).
    field_limit
        The state count up to which ``precompute=None`` computes the whole field.
    device
        ``"cpu"``, ``"cuda"`` or ``"auto"``.
    inflation
        ``"auto"`` (the default): what the run recorded when training calibrated it (``heuristic.json``
        in the run folder), else 1. A factor ``> 0`` the model's values are multiplied by (``1``
        opts out of a recorded calibration; below 1 shrinks a field that over-estimates), or ``"calibrated"``: the factor
        ``learnheur calibrate`` chose for this checkpoint on held-out scenarios (read from
        :func:`~learnheur.experiments.calibrate.calibration_path`; refused if the checkpoint changed
        since). A model trained with the asymmetric loss errs low on purpose; inflating it trades path
        cost for expansions. No guarantee depends on it: :class:`BoundedHeuristic` still clips the
        result to ``[h_adm, eps * h_adm]``, so the eps bound holds for every factor.
    clip
        ``"auto"`` (the default): what the run recorded (``heuristic.json``), else ``"h_adm"``.
        ``"h_adm"``: :class:`~learnheur.heuristics.BoundedHeuristic` (and ``astar(..., eps=)``) clips the
        values to ``[h_adm, eps * h_adm]``. ``"base"`` (map-shaped models): to ``[base, eps * base]``,
        ``base`` the admissible bound the field builds on (:class:`FieldBaseBound`, the obstacle-aware
        bound on ``DoubleIntegrator-v0``), a higher ceiling where the path must detour. Either keeps
        every path within ``eps`` of the optimum; a calibration is made for one clip.
    cached_goals
        How many goals' fields and tables are kept in a shared problem cache (problems made with
        ``Problem.with_endpoints``, e.g. every query of a ``.scen`` file); older goals are dropped
        and recomputed if queried again. Each costs a few map-sized arrays (about 6 MB on 512x512).
    symmetrize
        ``None`` (the default): what the run recorded. Map-shaped models on a domain with
        ``specs.field_symmetry == "d4"`` (a 4- or 8-connected grid, ``DoubleIntegrator-v0``): the
        field is the mean of the model's fields for the 8 rotations and reflections of the map, each
        turned back by :meth:`~learnheur.domain.Domain.turn_fields` (test-time augmentation: 8 maps
        in one batch, so about 8x the compute of one forward pass, still once per goal). Refused for
        per-state models and other domains.

    window
        ``"auto"`` (the default): what the run recorded (``heuristic.json``'s ``"window"``, for a model
        validated with one), else the domain's hint, ``specs.field_window`` (``DoubleIntegrator-v0``:
        32; grids: none). ``None``: a map-shaped model's forward pass covers the whole map. An integer
        ``m >= 0``: it covers only the box around the query's start and goal, grown by ``m`` cells on
        every side and outward to a multiple of 16 (so nearby queries share one pass); the field
        outside the box is the model's base bound (:meth:`field_base`), admissible, so the clip and
        every guarantee are unchanged and a search that leaves the box is still guided. On large maps
        with short or direct queries the pass then costs a fraction of the whole map's (the forward
        pass is the per-goal cost that decides wall-clock; see ``docs/studies/double-integrator.md``).
        A query whose start or goal the field does not hold (a goal region) takes the whole map. The
        values depend on the box, so on a shared problem cache each box of a goal is kept apart (the
        four latest per goal).

    Loading checks the checkpoint against the domain it is bound to (id, encoder, input shape) and
    raises :class:`~learnheur.models.CheckpointError` saying what differs. A NaN or infinite output
    raises :class:`NonFiniteHeuristicError` naming the state.
    """

    needs_bound = True

    def __init__(
        self,
        checkpoint: str | os.PathLike,
        *,
        precompute: bool | None = None,
        field_limit: int = 10_000,
        batch_size: int = 2048,
        device: str = "cpu",
        name: str | None = None,
        inflation: float | str = "auto",
        symmetrize: bool | None = None,
        cached_goals: int = CACHED_GOALS,
        clip: str = "auto",
        window: int | str | None = "auto",
    ):
        from learnheur.models.checkpoint import checkpoint_path
        from learnheur.models.training import load_model

        if window not in (None, "auto") and (
            isinstance(window, bool) or not isinstance(window, int) or window < 0
        ):
            raise ValueError(
                f"window must be 'auto', None (the whole map) or a margin of cells >= 0, got {window!r}"
            )

        if isinstance(cached_goals, bool) or not isinstance(cached_goals, int) or cached_goals < 1:
            raise ValueError(f"cached_goals must be a positive integer, got {cached_goals!r}")
        self.cached_goals = cached_goals
        #: ``"auto"`` (the domain's ``specs.field_window``), ``None`` (the whole map) or the margin
        #: (cells) around start and goal that a forward pass covers.
        self.window = window
        self.checkpoint = str(checkpoint_path(checkpoint))  # "pretrained:NAME": the shipped run folder
        self.model, self.metadata = load_model(self.checkpoint, device=device)
        self.device = next(self.model.parameters()).device
        self.scale = float(self.metadata["target"]["scale"])
        #: "state" (one forward pass per batch of states) or "field" (one per context and goal).
        self.kind = self.metadata["model"].get("kind", "state")
        if self.kind == "field":  # batch norms folded into the convolutions: about 5 % faster
            from learnheur.models.field import fused_for_inference

            self.model = fused_for_inference(self.model)
        # map-shaped models read images: channels-last convolutions are faster on a CPU (as in training)
        self._layout = _torch_layout(self.kind == "field" and self.device.type == "cpu")
        if self._layout is not None:
            self.model = self.model.to(memory_format=self._layout)
        self.precompute = precompute
        self.field_limit = int(field_limit)
        self.batch_size = int(batch_size)
        from learnheur import pretrained

        if name is None and pretrained.name_of(checkpoint) is not None:
            name = str(checkpoint)  # "pretrained:NAME", as it was asked for
        self.name = name or os.path.basename(os.path.normpath(self.checkpoint))
        recorded = _run_record(self.checkpoint)
        if symmetrize is None:
            symmetrize = bool(recorded.get("symmetrize", False))
        #: Whether the inflation is the one training recorded (applied, with a warning, elsewhere too).
        self.inflation_from_run = inflation == "auto" and "inflation" in recorded
        if inflation == "auto":
            inflation = recorded.get("inflation", 1.0)
        self._checked: set[Any] = set()
        self._token = object()  # this heuristic's key in a problem's cache
        self.forward_passes = 0  # batches run, for tests and reports
        if "window" in recorded:
            rec = recorded["window"]
            if rec is not None and (isinstance(rec, bool) or not isinstance(rec, int) or rec < 0):
                from learnheur.models.checkpoint import CheckpointError

                raise CheckpointError(
                    f"{self.checkpoint}: heuristic.json records window {rec!r}; it must be null (the "
                    "whole map) or a margin of cells >= 0"
                )
        #: The margin ``window="auto"`` stands for where the run recorded one (``"domain"``: none
        #: recorded, the domain's ``specs.field_window``).
        self._recorded_window = recorded.get("window", "domain")
        if clip == "auto":
            clip = recorded.get("clip", "h_adm")
        if clip not in CLIPS:
            raise ValueError(f"clip must be 'auto' or one of {', '.join(CLIPS)}, got {clip!r}")
        if clip == "base" and self.kind != "field":
            raise ValueError("clip='base' needs a map-shaped (field) model; this checkpoint is per-state")
        #: What :class:`BoundedHeuristic` clips this model's values to: ``"h_adm"`` or ``"base"``.
        self.clip = clip
        if inflation == "calibrated":
            from learnheur.heuristics.calibration import load_calibration

            self.calibration: dict[str, Any] | None = load_calibration(
                self.checkpoint, symmetrize=symmetrize, clip=clip
            )
            inflation = self.calibration["factor"]
        else:
            self.calibration = None
        if isinstance(inflation, bool) or not isinstance(inflation, (int, float)):
            raise ValueError(f"inflation must be a number > 0 or 'calibrated', got {inflation!r}")
        if not (math.isfinite(inflation) and inflation > 0):
            raise ValueError(f"inflation must be a finite number > 0, got {inflation!r}")
        #: The factor every value is multiplied by (1: the model's own estimate).
        self.inflation = float(inflation)
        self.symmetrize = bool(symmetrize)
        if window not in (None, "auto") and self.kind != "field":
            raise ValueError("window applies to map-shaped (field) models; this checkpoint is per-state")
        if self.symmetrize and self.kind != "field":
            raise ValueError("symmetrize applies to map-shaped (field) models; this checkpoint is per-state")
        if name is None and self.symmetrize:
            self.name = f"{self.name}-d4"
        if name is None and window not in (None, "auto"):
            self.name = f"{self.name}-w{window}"
        if name is None and self.inflation != 1.0:
            self.name = f"{self.name}x{self.inflation:g}"

    def clip_bound(self) -> Heuristic | None:
        """:class:`FieldBaseBound` with ``clip="base"``, else ``None`` (``h_adm``)."""
        return FieldBaseBound(self) if self.clip == "base" else None

    def clipped_form(self, domain, problem, graph, lower, eps):
        """The array form of ``BoundedHeuristic(self, eps, lower)`` over ``graph``, made in one pass,
        when ``lower`` is this model's own :class:`FieldBaseBound`, or the domain's ``h_adm`` where
        the field's base is ``h_adm`` itself and holds it exactly (whole numbers, as time steps and
        4-connected grid steps are: the float32 base then equals the float64 ``h_adm``, which the
        clip's pass checks); ``None`` otherwise (the general path gives the same values array by
        array). Cached with the field.

        The clip runs in the field's own ``(V, H, W)`` layout, from the forward pass's box and the
        base outside it, and the search reads it at each node's position (``INDEXED``; a state the
        field does not hold reads the outside slot, 0): nothing is gathered over every node per
        goal, and no full-map copy of the field is made.
        """
        if self.kind != "field":
            return None
        own = isinstance(lower, FieldBaseBound) and lower.learned._token is self._token
        if not own and not (
            type(lower) is AdmissibleHeuristic
            and domain.field_encoder_info().get("base", "h_adm") in (None, "h_adm")
        ):
            return None
        from learnheur.search.compiled import INDEXED, ArrayHeuristic, clipped_field, field_positions

        self.check(domain)
        slot = self._slot(domain, problem)
        fslot = self._field_slot(domain, problem, slot)
        base = self.field_base(domain, problem)
        pos = field_positions(domain, graph, base.shape)
        key = ("clipped-field", self.inflation, float(eps))
        table = fslot.get(key)
        if table is None:
            out = self._pass(domain, problem, slot, fslot)
            table, bad, whole = clipped_field(out, fslot.get("box"), base, self.inflation, eps)
            slot["base-is-whole"] = whole
            if bad >= 0:
                k, r, c = np.unravel_index(bad, base.shape)
                r0, _, c0, _ = fslot.get("box") or (0, 0, 0, 0)
                raise NonFiniteHeuristicError(
                    f"model {self.name!r} returned {out[k, r - r0, c - c0] * self.inflation} for "
                    f"{_reader(graph, pos, bad, base.shape)}"
                )
            fslot[key] = table
        if not own and not slot.get("base-is-whole", False):
            return None  # a float32 base is not exactly the float64 h_adm: the general path
        return _per_graph(ArrayHeuristic(INDEXED, table=table, index=pos), graph, fslot, key)

    def with_inflation(self, factor: float) -> LearnedHeuristic:
        """The same model at another inflation factor, sharing this one's fields (no new forward pass
        for a goal either has seen)."""
        import copy

        if isinstance(factor, bool) or not (
            isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0
        ):
            raise ValueError(f"inflation must be a finite number > 0, got {factor!r}")
        other = copy.copy(self)
        other.inflation = float(factor)
        other.inflation_from_run = False
        other.calibration = None
        base = self.name[: -len(f"x{self.inflation:g}")] if self.inflation != 1.0 else self.name
        other.name = base if factor == 1.0 else f"{base}x{factor:g}"
        return other

    def safeguarded(self, eps: float, **kwargs: Any):
        """This model behind a per-map safeguard at ``eps``
        (:class:`~learnheur.heuristics.safeguard.Safeguarded`): on each new map a short trial decides
        the inflation, or the admissible bound, weighted a little or not at all, where the field does
        not help; every path stays within ``eps``."""
        from learnheur.heuristics.safeguard import Safeguarded

        return Safeguarded(self, eps, **kwargs)

    def field(self, domain: Domain, problem: Problem) -> np.ndarray:
        """A map-shaped model's ``(V, H, W)`` field for ``problem``'s context and goal, before inflation.

        One forward pass, cached on the problem per goal: every query to that goal on that map
        (problems made with ``Problem.with_endpoints`` share the cache) reuses it. With a ``window``,
        the pass covers the query's box and the field outside it is the base bound; cached per box.
        """
        slot = self._slot(domain, problem)
        fslot = self._field_slot(domain, problem, slot)
        values = fslot.get("field")
        if values is None:
            out = self._pass(domain, problem, slot, fslot)
            box = fslot.get("box")
            if box is None:
                values = out.astype(np.float64)
            else:  # the base outside the box: admissible, the clip's own floor
                r0, r1, c0, c1 = box
                values = slot["base"].astype(np.float64)
                values[:, r0:r1, c0:c1] = out
            fslot["field"] = values
        return values

    def _pass(self, domain: Domain, problem: Problem, slot: dict, fslot: dict) -> np.ndarray:
        """The forward pass behind :meth:`field`: the model's output over the box ``fslot["box"]``
        (or the whole map), ``(V, h, w)``, float32 (float64 when symmetrized), cached in ``fslot``."""
        import torch

        out = fslot.get("out")
        if out is None:
            x, h = self._inputs(domain, problem, slot)
            box = fslot.get("box")
            if box is not None:
                r0, r1, c0, c1 = box
                x = np.ascontiguousarray(x[:, :, r0:r1, c0:c1])
                h = np.ascontiguousarray(h[:, :, r0:r1, c0:c1])
            x, h = torch.from_numpy(x), torch.from_numpy(h)
            with torch.no_grad():
                if self.symmetrize:
                    out = self._symmetrized(domain, x, h)
                else:
                    out = self._run(x, h)[0].cpu().contiguous().numpy()
                    self.forward_passes += 1
            fslot["out"] = out
            if self._margin(domain) is None:
                slot.pop("inputs")  # the base stays (``base``); the encoder's image is not needed again
        return out

    def _field_slot(self, domain: Domain, problem: Problem, slot: dict | None = None) -> dict:
        """The cache of what depends on the field for ``problem``: the goal's own (``_slot``) for a
        whole-map pass; with a ``window``, one entry per box inside it (``fslot["box"]`` the box
        ``(r0, r1, c0, c1)``, the four latest kept), or the goal's own where the box is the map."""
        if slot is None:
            slot = self._slot(domain, problem)
        box = self._box(domain, problem, slot)
        if box is None:
            return slot
        boxes = slot.get("boxes")
        if boxes is None:
            boxes = slot["boxes"] = LRU(4)
        fslot = boxes.entry(box)
        fslot["box"] = box
        return fslot

    def _margin(self, domain: Domain) -> int | None:
        """The window's margin on ``domain`` (``None``: the whole map)."""
        if self.kind != "field":
            return None
        if self.window != "auto":
            return self.window
        if self._recorded_window != "domain":
            return self._recorded_window
        return getattr(domain.specs, "field_window", None)

    def window_box(self, domain: Domain, problem: Problem) -> tuple[int, int, int, int] | None:
        """The box ``(r0, r1, c0, c1)`` (rows ``r0:r1``, columns ``c0:c1``) that the forward pass for
        ``problem`` covers with this heuristic's ``window``; ``None`` where it covers the whole map (no
        window, a box as large as the map, or a start or goal the field does not hold)."""
        return self._box(domain, problem, None)

    def _box(self, domain: Domain, problem: Problem, slot: dict | None):
        """:meth:`window_box`, the goal's cache ``slot`` given where the caller holds it."""
        m = self._margin(domain)
        if m is None or problem.start is None:
            return None
        if slot is None:
            slot = self._slot(domain, problem)
        where = domain.field_index(domain.states_to_array([problem.start, problem.goal]))
        k, r, c = (np.asarray(a, dtype=np.int64) for a in where)
        if (k < 0).any():
            return None
        _, _, hh, ww = self._inputs(domain, problem, slot)[0].shape
        q = _WINDOW_STEP
        r0, c0 = max(0, (int(r.min()) - m) // q * q), max(0, (int(c.min()) - m) // q * q)
        r1, c1 = min(hh, -(-(int(r.max()) + 1 + m) // q) * q), min(ww, -(-(int(c.max()) + 1 + m) // q) * q)
        if (r0, r1, c0, c1) == (0, hh, 0, ww):
            return None
        return (r0, r1, c0, c1)

    def _inputs(self, domain: Domain, problem: Problem, slot: dict) -> tuple[np.ndarray, np.ndarray]:
        """``Domain.field_inputs`` for ``problem``'s map and goal, ``(1, C, H, W)`` and ``(1, V, H, W)``
        float32, cached in ``slot`` with the base alone kept as ``slot["base"]`` (``(V, H, W)``)."""
        made = slot.get("inputs")
        if made is None:
            ctx = {k: np.asarray(v)[None] for k, v in problem.context.items()}
            goal = domain.states_to_array([problem.goal])
            made = tuple(np.ascontiguousarray(a, dtype=np.float32) for a in domain.field_inputs(ctx, goal))
            slot["inputs"] = made
            slot["base"] = made[1][0]
        return made

    def field_base(self, domain: Domain, problem: Problem) -> np.ndarray:
        """The admissible bound this map-shaped model's field builds on (``Domain.base_fields``),
        ``(V, H, W)`` float32, for ``problem``'s map and goal: a by-product of :meth:`field`, cached
        with it (computed without a forward pass when asked first)."""
        if self.kind != "field":
            raise ValueError(f"{self.name}: a per-state model has no field base; use the domain's h_adm")
        slot = self._slot(domain, problem)
        base = slot.get("base")
        return base if base is not None else self._inputs(domain, problem, slot)[1][0]

    def base_bound(self) -> FieldBaseBound:
        """The admissible bound this map-shaped model builds on, as a heuristic: pass it as the
        ``lower`` of :class:`~learnheur.heuristics.BoundedHeuristic` (``h.bounded(2, lower=h.base_bound())``)
        to clip the field to ``[base, eps * base]`` instead of ``[h_adm, eps * h_adm]``, at no extra
        cost. See :class:`FieldBaseBound`."""
        return FieldBaseBound(self)

    def _run(self, x, h):
        """The map-shaped model on inputs ``x`` and bounds ``h`` (already under ``no_grad``)."""
        x = x.to(self.device) if self._layout is None else x.to(self.device, memory_format=self._layout)
        return self.model(x, h.to(self.device))

    def _slot(self, domain: Domain, problem: Problem) -> dict:
        """This heuristic's cache for ``problem``'s goal (the ``cached_goals`` latest goals are kept)."""
        return per_goal(problem.cache, self._token, domain.key(problem.goal), self.cached_goals)

    def _symmetrized(self, domain: Domain, x, h) -> np.ndarray:
        """The mean of the model's fields over the map's 8 rotations and reflections, each turned back."""
        import torch

        require_d4(domain, "symmetrize")
        square = x.shape[-1] == x.shape[-2]
        if x.shape[-1] * x.shape[-2] > _SYMMETRIZE_BATCH_CELLS:
            # A large map's turns one at a time: a batch of eight 512x512 maps runs 2x slower than eight
            # passes (3.2 s against 1.5 s measured on a CPU), its activations leaving the caches.
            groups = [[e] for e in range(len(D4))]
        elif square:  # a square map's 8 turns are one batch
            groups = [list(range(len(D4)))]
        else:  # quarter turns change the shape: two batches
            groups = [[e for e in range(len(D4)) if D4[e][0] % 2 == q] for q in (0, 1)]
        total = None
        for group in groups:
            turn = domain.turn_fields
            xs = torch.cat([turn(x, e, "input") for e in group]).to(self.device)
            hs = torch.cat([turn(h, e, "field") for e in group]).to(self.device)
            out = self._run(xs, hs).double().cpu().contiguous()
            self.forward_passes += 1
            back = sum(turn(out[i : i + 1], e, "field", inverse=True) for i, e in enumerate(group))
            total = back if total is None else total + back
        return (total[0] / len(D4)).numpy()

    def predict(self, domain: Domain, problem: Problem, states: Sequence[State]) -> np.ndarray:
        """Model values for ``states`` of ``problem``: batches of ``batch_size`` states, or a lookup
        in the field of a map-shaped model."""
        if self.kind == "field":
            if len(states) == 0:
                return np.zeros(0)
            return self._lookup(domain, problem, domain.states_to_array(states), states.__getitem__)
        else:
            import torch

            out = []
            with torch.no_grad():
                for i in range(0, len(states), self.batch_size):
                    x = torch.from_numpy(domain.encode(problem, states[i : i + self.batch_size])).to(
                        self.device
                    )
                    out.append(self.model(x).double().cpu().numpy() * (self.scale * self.inflation))
                    self.forward_passes += 1
            values = np.concatenate(out) if out else np.zeros(0)
        return self._finite(values, states.__getitem__)

    def _lookup(self, domain: Domain, problem: Problem, arrays: np.ndarray, state_of) -> np.ndarray:
        """A map-shaped model's inflated values at the states ``arrays`` (the domain's state rows)."""
        slot, r, c = domain.field_index(arrays)
        values = self.field(domain, problem)[slot, r, c] * self.inflation
        outside = slot < 0  # states the field does not hold (an absorbing goal region): cost-to-go 0
        if outside.any():
            values[outside] = 0.0
        return self._finite(values, state_of)

    def _finite(self, values: np.ndarray, state_of) -> np.ndarray:
        """``values``, or :class:`NonFiniteHeuristicError` naming the first state (``state_of(i)``) with none."""
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise NonFiniteHeuristicError(
                f"model {self.name!r} returned {values[i]} for state {state_of(i)!r}"
            )
        return values

    def check(self, domain: Domain) -> None:
        """Refuse a domain the checkpoint was not made for (once per domain configuration), with a
        :class:`~learnheur.models.CheckpointError` naming what differs; binding calls it."""
        ident = (domain.id, repr(domain.params()))
        if ident not in self._checked:
            from learnheur.models.checkpoint import check_compatible

            check_compatible(self.metadata, domain, where=self.checkpoint)
            made_for = (self.calibration or {}).get("domain")
            here = {"id": domain.id, "params": json.loads(json.dumps(domain.params()))}
            if made_for is not None and made_for != here and self.inflation_from_run:
                import warnings

                warnings.warn(
                    f"{self.name}: the run was calibrated on {made_for['id']} {made_for['params']}; its "
                    f"factor {self.inflation:g} is applied to {here['id']} {here['params']} untested "
                    "(pass inflation=1 for the raw model, or calibrate on this domain)",
                    stacklevel=3,
                )
            elif made_for is not None and made_for != here:
                from learnheur.heuristics.calibration import CalibrationError, calibration_path

                raise CalibrationError(
                    f"{calibration_path(self.checkpoint, symmetrize=self.symmetrize, clip=self.clip)} was calibrated on {made_for['id']} "
                    f"{made_for['params']}, not on {here['id']} {here['params']}: calibrate on this domain "
                    "or pass a factor"
                )
            self._checked.add(ident)

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        if direction != "forward":
            raise ValueError("a learned cost-to-go estimates the cost to the goal: use it in forward search")
        self.check(domain)
        key = domain.key
        # Values live in the problem's cache: searches of one problem at several eps share them. The
        # cache is shared by every problem made with ``with_endpoints``, so it is kept per goal.
        cache: dict[Any, float] = self._field_slot(domain, problem).setdefault(("values", self.inflation), {})
        if self.precompute is True and not cache:
            states = domain.enumerate_states(problem)
            cache.update(zip(map(key, states), self.predict(domain, problem, states).tolist()))

        def values(batch: Sequence[State]) -> list[float]:
            missing = [s for s in batch if key(s) not in cache]
            if missing:
                cache.update(zip(map(key, missing), self.predict(domain, problem, missing).tolist()))
            return [cache[key(s)] for s in batch]

        return values

    def array_form(self, domain, problem, graph, *, direction="forward"):
        """A field over every node of ``graph``: one batched evaluation per problem, cached on it."""
        nodes = len(graph.indptr) - 1
        if (
            direction != "forward"
            or self.precompute is False
            or (self.precompute is None and nodes > self.field_limit and self.kind != "field")
        ):
            return None  # per-expansion batches in the Python engine
        from learnheur.search.compiled import INDEXED, TABLE, ArrayHeuristic, field_positions

        self.check(domain)
        slot = self._field_slot(domain, problem)
        if self.kind == "field":
            # the inflated field in its own layout, its outside slot 0, read at each node's position
            values = self.field(domain, problem)
            pos = field_positions(domain, graph, values.shape)
            key = ("indexed", self.inflation)
            table = slot.get(key)
            if table is None:
                table = _with_outside_slot(values, self.inflation)
                bad = np.flatnonzero(~np.isfinite(table))
                if len(bad):
                    j = int(bad[0])
                    raise NonFiniteHeuristicError(
                        f"model {self.name!r} returned {table[j]} for {_reader(graph, pos, j, values.shape)}"
                    )
                slot[key] = table
            return _per_graph(ArrayHeuristic(INDEXED, table=table, index=pos), graph, slot, key)
        key = ("table", id(graph), self.inflation)
        field = slot.get(key)
        if field is None:
            states = [graph.state_of(v) for v in range(len(graph.indptr) - 1)]
            field = self.predict(domain, problem, states)
            slot[key] = field
        return ArrayHeuristic(TABLE, table=field)


class FieldBaseBound(Heuristic):
    """The admissible bound a map-shaped model's field multiplies, as a heuristic.

    ``base`` is the domain's :meth:`~learnheur.domain.Domain.base_fields` for the map and goal (for
    ``DoubleIntegrator-v0`` the obstacle-aware bound ``max(h_adm, T(d8, |v|))``, for grids ``h_adm``
    itself). It is made with the model's inputs, so it costs nothing beyond the forward pass the
    field needs anyway; the states the field does not hold (an absorbing goal region, cost-to-go 0)
    get 0.

    Guarantee
    ---------
    **Admissible**: ``base`` never exceeds the exact cost-to-go and is at least ``h_adm`` (the
    contract of ``base_fields``, checked by :func:`~learnheur.testing.check_domain`). As the
    ``lower`` of :class:`~learnheur.heuristics.BoundedHeuristic` it gives the clip
    ``[base, eps * base]``, within ``eps`` of the optimum like ``[h_adm, eps * h_adm]`` and with a higher
    ceiling where ``base`` is the stronger bound, which is where ``h_adm``'s ceiling holds the field back
    (long detours: the exact cost-to-go far above ``eps * h_adm``). Consistency is not claimed. The
    base is float32: on a domain with non-integer costs it can differ from the exact value by a
    rounding error (about 1e-7 relative), above or below.

    Parameters
    ----------
    learned
        A map-shaped :class:`LearnedHeuristic`; its cache holds the base.
    """

    admissible = True

    def __init__(self, learned: LearnedHeuristic):
        if not isinstance(learned, LearnedHeuristic) or learned.kind != "field":
            raise ValueError("FieldBaseBound needs a map-shaped LearnedHeuristic (a field model)")
        self.learned = learned
        self.name = f"base({learned.name})"

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        if direction != "forward":
            raise ValueError("a field's base bounds the cost to the goal: use it in forward search")
        self.learned.check(domain)
        base = self.learned.field_base(domain, problem)

        def values(states: Sequence[State]) -> list[float]:
            if len(states) == 0:
                return []
            slot, r, c = (np.asarray(a) for a in domain.field_index(domain.states_to_array(states)))
            out = base[slot, r, c].astype(np.float64)
            out[slot < 0] = 0.0  # not in the field: goal states (``field_index``'s contract)
            return out.tolist()

        return with_scalar(values, lambda s: values([s])[0])

    def array_form(self, domain, problem, graph, *, direction="forward"):
        """The bound over every node of ``graph``, cached with the model's field for that goal: the
        base itself and an outside slot (0, for the goal states the field does not hold), read at each
        node's position (``INDEXED``; gathered per node for a grid's lattice loops)."""
        if direction != "forward":
            return None
        from learnheur.search.compiled import INDEXED, ArrayHeuristic, field_positions

        self.learned.check(domain)
        slot = self.learned._slot(domain, problem)
        base = self.learned.field_base(domain, problem)
        pos = field_positions(domain, graph, base.shape)
        table = slot.get("base-field")
        if table is None:
            table = slot["base-field"] = _with_outside_slot(base, 1.0)
        return _per_graph(ArrayHeuristic(INDEXED, table=table, index=pos), graph, slot, "base-field")

    def __repr__(self) -> str:
        return f"FieldBaseBound({self.learned!r})"


class OracleHeuristic(Heuristic):
    """The exact cost-to-go, by backward Dijkstra from the goal when bound (the physical limit).

    Admissible and consistent; unreachable states get ``inf``. Binding costs one exhaustive backward
    search, so it serves evaluation, not planning.
    """

    admissible = True
    consistent = True
    name = "oracle"

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        from learnheur.search.astar import best_first

        if direction != "forward":
            raise ValueError("the oracle gives cost to the goal: use it in forward search")
        exact = best_first(domain, problem, ZeroHeuristic(), direction="backward", prolong=math.inf).g
        key = domain.key
        inf = math.inf

        def one(s: State) -> float:
            return exact.get(key(s), inf)

        return with_scalar(lambda states: [one(s) for s in states], one)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        from learnheur.search.astar import best_first
        from learnheur.search.compiled import TABLE, ArrayHeuristic

        if direction != "forward":
            return None
        back = best_first(domain, problem, ZeroHeuristic(), direction="backward", prolong=math.inf)
        if back.arrays is None:
            return None
        return ArrayHeuristic(TABLE, table=back.arrays["g"])


def _with_outside_slot(field: np.ndarray, factor: float) -> np.ndarray:
    """``factor * field`` flat in float64, with the outside slot appended: 0, the cost-to-go of the
    states the field does not hold (an absorbing goal region), where :func:`field_positions` puts
    them. What an ``INDEXED`` form reads."""
    table = np.empty(field.size + 1)
    np.multiply(field.ravel(), factor, out=table[:-1])
    table[-1] = 0.0
    return table


def _reader(graph, pos, j: int, shape) -> str:
    """A state of ``graph`` that reads flat field position ``j`` (``pos``: the nodes' positions), or
    the slot itself where no node does: what an error about that position names."""
    nodes = np.flatnonzero(pos == j)
    if len(nodes):
        return f"state {graph.state_of(int(nodes[0]))!r}"
    return f"field slot {tuple(int(x) for x in np.unravel_index(j, shape))}"


def _per_graph(form, graph, cache: dict, key):
    """``form`` (``INDEXED``) as the search on ``graph`` reads it: as it is for the CSR loops, which
    read the field at each node's position; gathered once to one value per node (``TABLE``) and kept
    in ``cache`` beside ``key``'s table for a grid's lattice loops, which read a table per node."""
    if graph.lattice is None:
        return form
    made = cache.get(("per-node", key, id(graph)))
    if made is None or made[0] is not form.table or made[1] is not form.index:
        made = cache[("per-node", key, id(graph))] = (form.table, form.index, form.as_table())
    return made[2]


def _torch_layout(channels_last: bool):
    import torch

    return torch.channels_last if channels_last else None


def _run_record(checkpoint: str) -> dict[str, Any]:
    """The run's ``heuristic.json`` (how training calibrated it), or ``{}`` for a bare checkpoint."""
    from learnheur._io import read_json
    from learnheur.heuristics.calibration import HEURISTIC_FILE

    path = os.path.join(checkpoint, HEURISTIC_FILE)
    if not os.path.isfile(path):
        return {}
    try:
        record = read_json(path)
        if not isinstance(record, dict) or not isinstance(record.get("symmetrize", False), bool):
            raise ValueError("not a record")
    except (OSError, ValueError) as exc:
        from learnheur.models.checkpoint import CheckpointError

        raise CheckpointError(
            f"{path} is not a valid learnheur run record ({exc}): delete it or retrain"
        ) from None
    return record
