"""Design problems and results: the optimisation part of the JSON contract v1."""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

from solver.models import (
    MAX_ABSORBERS,
    TINY,
    Absorber,
    Integer,
    LoadModel,
    NonNegative,
    Real,
    Scenario,
    unit_of,
)

#: Largest number of scenarios in one problem.
MAX_SCENARIOS = 64
#: Largest `time_limit`, s.
MAX_TIME_LIMIT = 24 * 3600.0
#: Largest `max_evaluations`.
MAX_EVALUATIONS = 10_000_000

#: Largest number of absorbers tuned together.
MAX_TUNED = 8

Quantity = Literal["displacement", "velocity", "acceleration", "relative_displacement"]
Method = Literal["auto", "ipopt", "optuna", "slp", "pareto"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SubsystemAbsorberRef(_Model):
    """Absorber `absorber` of subsystem `subsystem` (the next index past its absorbers adds
    one)."""

    subsystem: Integer = Field(ge=0, description="Index of the subsystem.")
    absorber: Integer = Field(0, ge=0, description="Index among the subsystem's absorbers.")


class BeamAbsorberRef(_Model):
    """Beam absorber `beam_absorber` of the scenarios (its position stays; the design gives
    its mass, stiffness and damping)."""

    beam_absorber: Integer = Field(ge=0, description="Index among the scenario's beam absorbers.")


def _tuned_kind(value: object) -> str:
    beam = isinstance(value, BeamAbsorberRef) or (
        isinstance(value, dict) and "beam_absorber" in value
    )
    return "(beam absorber)" if beam else "(subsystem absorber)"


#: A tuned absorber. (Union members are tagged in parentheses, which error locations leave
#: out: `service.fields.field_error`.)
Tuned = Annotated[
    Annotated[SubsystemAbsorberRef, Tag("(subsystem absorber)")]
    | Annotated[BeamAbsorberRef, Tag("(beam absorber)")],
    Discriminator(_tuned_kind),
]


class StationObjective(_Model):
    """A beam quantity at one of the scenarios' stations."""

    station: Integer = Field(ge=0, description="Index among the scenario's stations.")
    quantity: Literal["deflection", "acceleration"]


def _objective_kind(value: object) -> str:
    return "(station)" if isinstance(value, dict | StationObjective) else "(quantity)"


#: A subsystem's quantity, or a station's.
Objective = Annotated[
    Annotated[Quantity, Tag("(quantity)")] | Annotated[StationObjective, Tag("(station)")],
    Discriminator(_objective_kind),
]


Interval = Annotated[
    tuple[NonNegative, NonNegative],
    Field(description="[lo, hi]; equal bounds fix the variable."),
]


class Bounds(_Model):
    """Search box of the absorber parameters; searched in log scale."""

    mass: Interval = Field(description="Absorber mass MA bounds, kg (lo > 0).")
    stiffness: Interval = Field(description="Absorber stiffness KA bounds, N/m (lo > 0).")
    damping: Interval = Field(description="Absorber damping CA bounds, N s/m.")

    @field_validator("mass", "stiffness", "damping")
    @classmethod
    def _ordered(cls, v: tuple[float, float], info: ValidationInfo) -> tuple[float, float]:
        lo, hi = v
        if lo > hi:
            raise ValueError(f"lower bound {lo} exceeds upper bound {hi}")
        if info.field_name in ("mass", "stiffness") and lo < TINY:
            raise ValueError(f"lower bound must be at least {TINY:g}, got {lo}")
        if hi < TINY and not (info.field_name == "damping" and hi == 0.0):
            raise ValueError(f"upper bound must be at least {TINY:g}, got {hi}")
        return v

    def as_rows(self) -> list[tuple[float, float]]:
        """``[(lo, hi)]`` for mass, stiffness, damping."""
        return [self.mass, self.stiffness, self.damping]


def _boxes_kind(value: object) -> str:
    return "(boxes)" if isinstance(value, list) else "(box)"


#: One search box shared by every tuned absorber, or one per `tune` item.
Boxes = Annotated[
    Annotated[Bounds, Tag("(box)")]
    | Annotated[list[Annotated[Bounds, Field()]], Tag("(boxes)"), Field(max_length=MAX_TUNED)],
    Discriminator(_boxes_kind),
]

Fraction = Annotated[Real, Field(ge=0.0, lt=1.0)]


class Tolerances(_Model):
    """Relative tolerances of the built system: the objective is the worst case over the box
    of ``1 +- r`` on each (the absorber's: the built absorber is the design times factors in
    the box)."""

    stiffness: Fraction = Field(0.0, description="The absorber's stiffness, -.")
    mass: Fraction = Field(0.0, description="The absorber's mass, -.")
    damping: Fraction = Field(0.0, description="The absorber's damping, -.")
    subsystem_stiffness: Fraction = Field(0.0, description="The subsystem's stiffness, -.")
    subsystem_mass: Fraction = Field(0.0, description="The subsystem's mass, -.")

    @property
    def absorber(self) -> dict[str, float]:
        """The absorber's nonzero tolerances by design variable (``mass``, ...)."""
        given = {"mass": self.mass, "stiffness": self.stiffness, "damping": self.damping}
        return {k: r for k, r in given.items() if r > 0.0}

    @property
    def subsystem(self) -> dict[str, float]:
        """The subsystem's nonzero tolerances by field (``stiffness``, ``mass``)."""
        given = {"stiffness": self.subsystem_stiffness, "mass": self.subsystem_mass}
        return {k: r for k, r in given.items() if r > 0.0}


def built(
    design: tuple[float, ...] | None, factors: tuple[float, float, float]
) -> tuple[float, ...] | None:
    """The absorber built for `design` (mass, stiffness, damping; None: none) with
    `factors` on each."""
    if design is None:
        return None
    return (design[0] * factors[0], design[1] * factors[1], design[2] * factors[2])


class DesignProblem(_Model):
    """Tune the absorber of one subsystem (or several absorbers, `tune`) over one or more
    scenarios."""

    scenarios: list[Scenario] = Field(min_length=1, max_length=MAX_SCENARIOS)
    tune: list[Tuned] | None = Field(
        None,
        min_length=1,
        max_length=MAX_TUNED,
        description="The absorbers tuned together, each `{subsystem, absorber}` or "
        "`{beam_absorber}` (null: the absorber of `subsystem`, v1). The others stay as given.",
    )
    subsystem: Integer = Field(
        0,
        ge=0,
        validate_default=True,  # (the default index must exist, too)
        description="Index of the subsystem whose quantity is the objective (and, without "
        "`tune`, carrying the absorber).",
    )
    objective: Objective = Field(
        "relative_displacement",
        description="Peak quantity of `subsystem` to minimise, or a station's "
        "`{station, quantity}`.",
    )
    aggregate: Literal["max", "mean"] = Field(
        "max", description="Over scenarios: worst case (max) or mean of the peaks."
    )
    bounds: Boxes = Field(
        description="Search box: one shared by every tuned absorber, or one per `tune` item."
    )
    max_absorber_stroke: Real | None = Field(
        None, gt=0.0, description="Upper limit of every tuned absorber's peak stroke, m."
    )
    max_total_absorber_mass: Real | None = Field(
        None, gt=0.0, description="Upper limit of the tuned absorbers' mass in all, kg."
    )
    max_station_acceleration: Real | None = Field(
        None,
        gt=0.0,
        description="Upper limit of the peak beam acceleration at every station, m/s^2.",
    )
    method: Method = "auto"
    seed: Integer = Field(0, ge=0, le=2**32 - 1, description="Seed of every random choice.")
    max_evaluations: Integer | None = Field(
        None, ge=1, le=MAX_EVALUATIONS, description="Budget of design evaluations."
    )
    time_limit: Real = Field(60.0, gt=0.0, le=MAX_TIME_LIMIT, description="Wall-time budget, s.")
    tolerances: Tolerances | None = Field(
        None,
        description="Relative tolerances: the objective becomes the worst case over their box "
        "(and over the scenarios' ranges), `DesignResult.worst_case` says where (one "
        "absorber of `subsystem`, v1).",
    )

    #: Per scenario, factors on the design's (mass, stiffness, damping): the absorber built
    #: at a worst point of the absorber's tolerances (`optim.robust`); None: all ones.
    _factors: tuple[tuple[float, float, float], ...] | None = PrivateAttr(None)

    @property
    def continuous(self) -> bool:
        """Whether the objective is a worst case over a continuum (ranges, tolerances)."""
        tol = self.tolerances is not None and (
            bool(self.tolerances.subsystem) or bool(self.tolerances.absorber)
        )
        return tol or any(s.ranges for s in self.scenarios)

    def factors(self, i: int) -> tuple[float, float, float]:
        """Scenario i's factors on the design (see `_factors`)."""
        return (1.0, 1.0, 1.0) if self._factors is None else self._factors[i]

    def with_factors(self, factors: list[tuple[float, float, float]]) -> DesignProblem:
        """This problem with per-scenario factors on the design."""
        out = self.model_copy()
        out._factors = tuple(factors)
        return out

    def built(self, i: int, design: tuple[float, ...] | None) -> tuple[float, ...] | None:
        """The absorber built in scenario i for `design` (None: none)."""
        return built(design, self.factors(i))

    @field_validator("scenarios")
    @classmethod
    def _fast_enough(cls, scenarios: list[Scenario]) -> list[Scenario]:
        for i, scn in enumerate(scenarios):
            if scn.load_model == LoadModel.moving_mass and not scn.collocated:
                raise ValueError(
                    f"scenarios[{i}].load_model: moving_mass on a beam other than one "
                    "pinned-pinned span, on imported modes or with beam absorbers is "
                    "simulated by time integration only, too slow to tune an absorber on; "
                    "give linear_inertia or moving_force"
                )
        return scenarios

    @property
    def tuned(self) -> list[Tuned]:
        """The tuned absorbers in design order: `tune`, or the absorber of `subsystem`."""
        return (
            list(self.tune)
            if self.tune is not None
            else [SubsystemAbsorberRef(subsystem=self.subsystem)]
        )

    @property
    def general(self) -> bool:
        """Whether the problem goes beyond v1's (one absorber, on the subsystem whose quantity
        is the objective, no other limit than the stroke's): the batched screen, the casadi
        twin, the baselines and the robust search are v1's; a general problem is evaluated
        by the simulation of each design (`optim.evaluate`)."""
        v1 = [SubsystemAbsorberRef(subsystem=self.subsystem)]
        return (
            self.tuned != v1
            or any(
                self.subsystem >= len(s.subsystems) or len(s.subsystems[self.subsystem].fitted) > 1
                for s in self.scenarios
            )
            or isinstance(self.objective, StationObjective)
            or self.max_station_acceleration is not None
            or self.max_total_absorber_mass is not None
        )

    @property
    def quantity(self) -> str:
        """The objective as a result field's name: ``relative_displacement`` (of
        `subsystem`), or ``stations[k].acceleration``."""
        o = self.objective
        return o if isinstance(o, str) else f"stations[{o.station}].{o.quantity}"

    @property
    def unit(self) -> str:
        """The objective's unit."""
        o = self.objective
        return unit_of(o if isinstance(o, str) else o.quantity)

    def bounds_of(self, i: int) -> Bounds:
        """The search box of tuned absorber i."""
        return self.bounds[i] if isinstance(self.bounds, list) else self.bounds

    @field_validator("tune")
    @classmethod
    def _tuned_exist(cls, tune: list[Tuned] | None, info: ValidationInfo) -> list[Tuned] | None:
        if tune is None:
            return tune
        seen = set()
        for n, ref in enumerate(tune):
            if ref in seen:
                raise ValueError(f"tune[{n}] repeats an earlier item")
            seen.add(ref)
        for i, scn in enumerate(info.data.get("scenarios") or []):
            _no_ranges(i, scn, "tune")
            added: dict[int, list[int]] = {}
            for n, ref in enumerate(tune):
                if isinstance(ref, BeamAbsorberRef):
                    if ref.beam_absorber >= len(scn.beam_absorbers):
                        raise ValueError(
                            f"tune[{n}]: scenarios[{i}] has {len(scn.beam_absorbers)} beam "
                            f"absorbers; no index {ref.beam_absorber}"
                        )
                    continue
                j = ref.subsystem
                if j >= len(scn.subsystems):
                    raise ValueError(
                        f"tune[{n}]: scenarios[{i}] has {len(scn.subsystems)} subsystems; "
                        f"no index {j}"
                    )
                have = len(scn.subsystems[j].fitted)
                if ref.absorber >= have:
                    added.setdefault(j, []).append(ref.absorber)
            for j, idx in added.items():
                have = len(scn.subsystems[j].fitted)
                if sorted(idx) != list(range(have, have + len(idx))):
                    raise ValueError(
                        f"tune: scenarios[{i}].subsystems[{j}] has {have} absorbers; the ones "
                        f"tuned beyond them must be the next indices {have}, {have + 1}, ..."
                    )
                if have + len(idx) > MAX_ABSORBERS:
                    raise ValueError(
                        f"tune: scenarios[{i}].subsystems[{j}] would carry "
                        f"{have + len(idx)} absorbers; at most {MAX_ABSORBERS}"
                    )
        return tune

    @field_validator("subsystem")
    @classmethod
    def _subsystem_exists(cls, j: int, info: ValidationInfo) -> int:
        if info.data.get("tune") is not None:
            return j  # only a subsystem objective needs it (`_station_exists`)
        for i, scn in enumerate(info.data.get("scenarios") or []):
            if j >= len(scn.subsystems):
                raise ValueError(
                    f"scenarios[{i}] has {len(scn.subsystems)} subsystems; no index {j}"
                )
            if scn.subsystems[j].absorbers is not None and info.data.get("tune") is None:
                raise ValueError(
                    f"scenarios[{i}].subsystems[{j}].absorbers: without `tune` a design "
                    "problem tunes the one absorber of `subsystem`; say which of its "
                    "absorbers are tuned in `tune`, or give it one `absorber`, or none"
                )
        return j

    @field_validator("objective")
    @classmethod
    def _station_exists(cls, objective: Objective, info: ValidationInfo) -> Objective:
        j = info.data.get("subsystem")
        if isinstance(objective, str) and info.data.get("tune") is not None and j is not None:
            for i, scn in enumerate(info.data.get("scenarios") or []):
                if j >= len(scn.subsystems):
                    raise ValueError(
                        f"a quantity of `subsystem` {j}, but scenarios[{i}] has "
                        f"{len(scn.subsystems)} subsystems; name another, or a station's "
                        "`{station, quantity}`"
                    )
        if isinstance(objective, StationObjective):
            for i, scn in enumerate(info.data.get("scenarios") or []):
                _no_ranges(i, scn, "a station objective")
                if objective.station >= len(scn.stations):
                    raise ValueError(
                        f"scenarios[{i}] has {len(scn.stations)} stations; no index "
                        f"{objective.station}"
                    )
        return objective

    @field_validator("bounds")
    @classmethod
    def _one_box_per_tuned(
        cls, bounds: Bounds | list[Bounds], info: ValidationInfo
    ) -> Bounds | list[Bounds]:
        if isinstance(bounds, list):
            tune = info.data.get("tune")
            n = 1 if tune is None else len(tune)
            if len(bounds) != n:
                raise ValueError(
                    f"{len(bounds)} boxes for {n} tuned absorbers: give one shared box, or "
                    "one per `tune` item"
                )
        return bounds

    @field_validator("max_total_absorber_mass")
    @classmethod
    def _masses_fit(cls, limit: float | None, info: ValidationInfo) -> float | None:
        bounds = info.data.get("bounds")
        if limit is None or bounds is None:
            return limit
        for i, scn in enumerate(info.data.get("scenarios") or []):
            _no_ranges(i, scn, "max_total_absorber_mass")
        tune = info.data.get("tune")
        n = 1 if tune is None else len(tune)
        least = sum(b.mass[0] for b in bounds) if isinstance(bounds, list) else n * bounds.mass[0]
        if least > limit * (1 + 1e-12):
            raise ValueError(
                f"the tuned absorbers' least masses (`bounds`) sum to {least:g} kg, above "
                f"{limit:g} kg"
            )
        return limit

    @field_validator("max_station_acceleration")
    @classmethod
    def _stations_given(cls, limit: float | None, info: ValidationInfo) -> float | None:
        if limit is None:
            return limit
        for i, scn in enumerate(info.data.get("scenarios") or []):
            _no_ranges(i, scn, "max_station_acceleration")
            if not scn.stations:
                raise ValueError(f"scenarios[{i}] has no stations to limit")
        return limit

    @field_validator("aggregate")
    @classmethod
    def _worst_of_a_continuum(cls, aggregate: str, info: ValidationInfo) -> str:
        ranged = [i for i, s in enumerate(info.data.get("scenarios") or []) if s.ranges]
        if aggregate == "mean" and ranged:
            raise ValueError(
                f"scenarios[{ranged[0]}] has a range, over which the objective is the worst "
                "case: give aggregate max"
            )
        return aggregate

    @model_validator(mode="after")
    def _tolerances_for_one(self) -> DesignProblem:
        if self.tolerances is not None and self.general:
            raise ValueError(
                "tolerances: a worst case over tolerances tunes the one absorber of "
                "`subsystem` on its own quantity (v1); leave out `tune`, station objectives "
                "and limits, or the tolerances",
            )
        return self

    def with_subsystem_stiffness(self, factor: float) -> DesignProblem:
        """The same problem with the tuned subsystem's stiffness times `factor` in every
        scenario."""
        j = self.subsystem
        scenarios = []
        for s in self.scenarios:
            subs = list(s.subsystems)
            subs[j] = subs[j].model_copy(update={"stiffness": subs[j].stiffness * factor})
            scenarios.append(s.model_copy(update={"subsystems": subs}))
        return self.model_copy(update={"scenarios": scenarios})

    def under(self, load_model: LoadModel) -> DesignProblem:
        """The same problem with every scenario under `load_model`."""
        scenarios = [s.model_copy(update={"load_model": load_model}) for s in self.scenarios]
        return self.model_copy(update={"scenarios": scenarios})


class Status(StrEnum):
    """How an optimisation ended."""

    converged = "converged"
    #: the method stopped at its own iteration limit without passing its convergence test
    not_converged = "not_converged"
    budget_exhausted = "budget_exhausted"
    infeasible = "infeasible"
    #: numerical trouble (reported in `message`, never raised)
    failed = "failed"
    #: no design within the bounds beats the bare subsystem; `message` says why, physically
    no_benefit = "no_benefit"


class ScenarioValue(_Model):
    """Full-accuracy values of the design on one scenario."""

    objective: float = Field(description="Peak of the objective quantity, its unit.")
    absorber_stroke: float = Field(description="Peak absorber stroke (the tuned ones' worst), m.")
    station_acceleration: float | None = Field(
        None,
        description="With `max_station_acceleration`: the worst station's peak acceleration, "
        "m/s^2.",
    )


class Baselines(_Model):
    """Aggregated objective of the reference designs: a mapping by name. Each classical
    tuning (`optim.baselines`) has the optimum's absorber mass; the three added in v1.1 are
    absent from results stored before them."""

    no_absorber: float
    den_hartog: float = Field(
        description="Den Hartog's tuning (undamped subsystem, harmonic force; damping ratio "
        "against the subsystem's frequency)."
    )
    warburton_h2: float | None = Field(
        None,
        description="Warburton's H2 optimum (undamped subsystem, white-noise force; damping "
        "ratio against the absorber's frequency).",
    )
    nishihara_asami_hinf: float | None = Field(
        None,
        description="Nishihara and Asami's exact H-infinity optimum (undamped subsystem, "
        "harmonic force; damping ratio against the absorber's frequency).",
    )
    damped_hinf: float | None = Field(
        None,
        description="The numerical H-infinity optimum of the subsystem as it is, damped "
        "(harmonic force on it).",
    )


class ModelCheck(_Model):
    """The returned design and the bare subsystem re-evaluated under the full load model."""

    load_model: Literal["moving_mass"] = "moving_mass"
    objective: float = Field(description="Aggregated objective of the design under it.")
    no_absorber: float = Field(description="Aggregated objective of the bare subsystem.")
    difference: float = Field(
        description="objective under the full model / objective as optimised - 1."
    )


class FrontPoint(_Model):
    """One design of the mass-objective Pareto front."""

    absorber: Absorber = Field(description="The (first tuned) absorber.")
    objective: float
    absorbers: list[Absorber] | None = Field(
        None, description="With several tuned absorbers: each, in `tune` order."
    )
    total_mass: float | None = Field(
        None, description="With several tuned absorbers: their mass in all, kg."
    )


class HistoryPoint(_Model):
    """Best objective found after a number of evaluations."""

    evaluations: int
    objective: float


#: The stiffness factors of `DesignResult.detuning`.
DETUNING_FACTORS = (0.9, 0.95, 1.05, 1.1)


class DetuningPoint(_Model):
    """The objective of the returned design with one stiffness scaled."""

    variable: Literal["absorber_stiffness", "subsystem_stiffness"]
    factor: float = Field(description="The stiffness's factor, -.")
    objective: float = Field(description="Aggregated objective, its unit.")


class WorstCase(_Model):
    """Where the worst point of the ranges and tolerances lies for the returned design, and
    how the search of it ended."""

    scenario: int = Field(description="Index of the scenario the worst point is in.")
    where: dict[str, float] = Field(
        description="The ranged inputs (`loads[0].speed`, ...) and tolerance factors "
        "(`subsystem_stiffness`: 1.15, ...) there."
    )
    objective: float = Field(description="The objective there, its unit.")
    points: int = Field(description="Worst points the optimisers worked on (the active set).")
    rounds: int = Field(description="Optimisations run, one per growth of the set.")
    converged: bool = Field(
        description="Whether the continuum's worst is within `optim.robust.ROBUST_RTOL` of "
        "the active set's."
    )


class DesignResult(_Model):
    """The tuned absorber and how good it is."""

    absorber: Absorber = Field(description="The tuned absorber (with `tune`: the first).")
    absorbers: list[Absorber] = Field(
        default_factory=list,
        description="Every tuned absorber, in `tune` order (empty in results stored before v1.1).",
    )
    objective: float = Field(description="Full-accuracy aggregated objective of `absorber`.")
    baselines: Baselines
    reduction: float = Field(description="1 - objective / baselines.no_absorber.")
    absorber_stroke: float = Field(
        description="Worst peak stroke over scenarios (and over the tuned absorbers), m."
    )
    feasible: bool
    scenarios: list[ScenarioValue]
    front: list[FrontPoint] | None = None
    model_check: ModelCheck | None = Field(
        default=None,
        description="When a scenario uses linear_inertia or moving_force: the design and the "
        "bare subsystem under moving_mass (null when every scenario already uses it).",
    )
    method: Method = Field(description="The method that ran (it may differ from the asked).")
    status: Status
    message: str
    evaluations: int
    wall_time: float = Field(description="s.")
    seed: int
    history: list[HistoryPoint]
    worst_case: WorstCase | None = Field(
        None, description="With ranges or tolerances: where the worst point lies."
    )
    detuning: list[DetuningPoint] = Field(
        default_factory=list,
        description="The objective with the absorber's, then the subsystem's stiffness at 0.9, "
        "0.95, 1.05 and 1.1 times its value: how sharp the optimum is (empty in results "
        "stored before v1.1, or when the time limit left no time for it).",
    )


def _no_ranges(i: int, scn: Scenario, what: str) -> None:
    """Refuse a range of scenario i for `what` (the worst case over a continuum is v1's)."""
    if scn.ranges:
        field, _ = scn.ranges[0]
        raise ValueError(
            f"scenarios[{i}].{field} is a range: a worst case over ranges tunes the one "
            f"absorber of `subsystem` on its own quantity (v1), not with {what}"
        )


def log_box(problem: DesignProblem) -> tuple[list[float], list[float], list[bool]]:
    """Log-scale box ``(lo, hi, free)`` per variable (mass, stiffness, damping of each tuned
    absorber in turn); a zero damping bound maps to a tiny one.

    Zero lies at minus infinity in log scale: a damping lower bound of 0 is searched from
    ``1e-6 * hi`` (a damping ratio of about a millionth of the upper one); damping bounds
    ``[0, 0]`` fix it at exactly 0 (log -inf).
    """
    lo, hi, free = [], [], []
    rows = [r for i in range(len(problem.tuned)) for r in problem.bounds_of(i).as_rows()]
    for a, b in rows:
        if b == 0.0:  # damping fixed at zero: minus infinity in log scale, exp gives 0
            lo.append(-math.inf)
            hi.append(-math.inf)
            free.append(False)
            continue
        a_eff = a if a > 0 else b * 1e-6
        lo.append(math.log(a_eff))
        hi.append(math.log(b))
        free.append(b > a)
    return lo, hi, free
