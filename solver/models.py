"""Input and result models of the solver: the JSON contract v1.

The same pydantic models validate Python calls and HTTP bodies. All quantities are SI.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from enum import StrEnum
from typing import Annotated, Any, Literal, NamedTuple, get_args

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    ValidationError,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    field_validator,
    model_validator,
)

from solver.modes import unstable
from solver.trains import Preset, hslm_axles

#: Largest number of beam modes a scenario may ask for.
MAX_MODES = 500
#: The first count of modes "auto" tries (then doubled).
AUTO_MODES = 10
#: Largest number of moving loads in one scenario.
MAX_LOADS = 50
#: Most ranged inputs in one scenario (`simulate` takes one; a design problem's worst case
#: takes them all).
MAX_RANGES = 2
#: Largest number of axles in one scenario (a train counts each; HSLM-A1 has 50).
MAX_AXLES = 200
#: Largest number of subsystems in one scenario.
MAX_SUBSYSTEMS = 16
#: Most absorbers on one subsystem.
MAX_ABSORBERS = 8
#: Largest number of stations (beam points reported) in one scenario.
MAX_STATIONS = 64
#: Largest simulated window, s.
MAX_DURATION = 3600.0
#: Bound on ``modes * (loads + subsystems) * duration`` (mode-seconds), the work a scenario asks.
MAX_WORK = 2.0e5
#: Largest number of series samples a simulation may return.
MAX_SAMPLES = 100_000

#: Magnitude bounds of every physical input (SI): far outside any structure's values, and
#: narrow enough that products and powers of a few of them stay normal floating-point numbers.
TINY, HUGE = 1e-30, 1e30


def _magnitude(x: float) -> float:
    if x != 0.0 and not TINY <= x <= HUGE:
        raise ValueError(
            f"must be between {TINY:g} and {HUGE:g} (SI units; beyond, the computation "
            f"underflows or overflows), got {x!r}"
        )
    return x


_SCALE = {"maximum": HUGE}
#: A real number given as a number (strict: not a boolean, not a string), finite.
Real = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[Real, Field(gt=0.0, json_schema_extra=_SCALE), AfterValidator(_magnitude)]
NonNegative = Annotated[Real, Field(ge=0.0, json_schema_extra=_SCALE), AfterValidator(_magnitude)]
#: An integer given as a JSON integer (not a boolean, not a float).
Integer = Annotated[int, Field(strict=True)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LoadModel(StrEnum):
    """How a moving load acts on the beam: ``moving_mass`` is the complete model (the load's
    full inertia, Coriolis and centripetal terms), the default; ``linear_inertia`` is the
    paper's approximation (the loads' mass smeared over the span); ``moving_force`` its
    weight alone."""

    moving_force = "moving_force"
    linear_inertia = "linear_inertia"
    moving_mass = "moving_mass"


class Coupling(StrEnum):
    """Whether subsystems load the beam back."""

    one_way = "one_way"
    two_way = "two_way"


Support = Literal["pinned", "clamped", "free"]
#: Largest number of spans of a continuous beam.
MAX_SPANS = 10
#: Shortest span, as a share of the beam's length (shorter ones make the modes' conditions
#: singular to rounding).
MIN_SPAN_SHARE = 1e-3


class Beam(_Model):
    """Uniform Euler-Bernoulli beam: one span or several continuous ones over pinned
    intermediate supports, each end pinned, clamped or free."""

    length: Positive = Field(description="Span l, m.")
    youngs_modulus: Positive = Field(description="Young's modulus E, Pa.")
    second_moment_of_area: Positive = Field(description="Second moment of area I, m^4.")
    cross_section_area: Positive = Field(description="Cross-section area A, m^2.")
    density: Positive = Field(description="Density rho, kg/m^3.")
    damping_ratio: Real = Field(0.0, ge=0.0, lt=1.0, description="Modal damping ratio zeta, -.")
    spans: tuple[Positive, ...] | None = Field(
        None,
        min_length=1,
        max_length=MAX_SPANS,
        description="Span lengths from the left end, m, over pinned intermediate supports; "
        "their sum is `length`. Default: one span.",
    )
    supports: tuple[Support, Support] = Field(
        ("pinned", "pinned"), description="Left and right end: pinned, clamped or free."
    )

    @field_validator("spans")
    @classmethod
    def _sum(
        cls, spans: tuple[float, ...] | None, info: ValidationInfo
    ) -> tuple[float, ...] | None:
        length = info.data.get("length")
        if spans is not None and length is not None:
            total = math.fsum(spans)
            if abs(total - length) > 1e-9 * length:
                raise ValueError(f"their sum {total:.12g} m differs from `length` {length:.12g} m")
            short = min(spans)
            if short < MIN_SPAN_SHARE * length:
                raise ValueError(
                    f"a span of {short:.6g} m is less than {MIN_SPAN_SHARE:g} of the length "
                    f"{length:.6g} m: merge it into its neighbour or clamp that end"
                )
        return spans

    @field_validator("supports", mode="before")
    @classmethod
    def _two(cls, supports: object) -> object:
        if isinstance(supports, list | tuple) and len(supports) != 2:
            raise ValueError(f"give 2 items, the left end and the right, got {len(supports)}")
        return supports

    @field_validator("supports")
    @classmethod
    def _stable(cls, supports: tuple[str, str], info: ValidationInfo) -> tuple[str, str]:
        if "spans" not in info.data:
            return supports
        spans = info.data["spans"]
        count = 1 if spans is None else len(spans)
        if unstable(count, supports):
            raise ValueError(
                f"{list(supports)} over {count} span(s) leave the beam free to move as a "
                "rigid body; clamp an end or support it at two points at least"
            )
        return supports

    @property
    def span_lengths(self) -> tuple[float, ...]:
        """The spans, m (one span of `length` by default)."""
        return (self.length,) if self.spans is None else tuple(self.spans)

    @property
    def simply_supported(self) -> bool:
        """Whether the beam is one pinned-pinned span (modes ``sin(m pi x / l)``)."""
        return len(self.span_lengths) == 1 and self.supports == ("pinned", "pinned")

    @property
    def midspan(self) -> float:
        """Where ``midspan_deflection`` is taken, m: the middle of the longest span (the
        first of equal ones); ``length / 2`` for one span."""
        spans = self.span_lengths
        k = max(range(len(spans)), key=lambda i: (spans[i], -i))
        return math.fsum(spans[:k]) + 0.5 * spans[k]

    @property
    def mass_per_length(self) -> float:
        """Mass per unit length rho A, kg/m."""
        return self.density * self.cross_section_area

    @property
    def total_mass(self) -> float:
        """Mass of the span rho A l, kg."""
        return self.mass_per_length * self.length


#: Shortest crossing of the beam by a load, as a share of the time it leaves (a double's
#: resolution of times is 2e-16 of them; events closer than this are not resolved).
TIME_RESOLUTION = 1e-9
#: Most stations of an imported modal model.
MAX_MODAL_STATIONS = 2001
#: Bound on ``stations x loads`` of an imported modal model: each load's crossing of each
#: element is one segment of the closed form.
MAX_CROSSINGS = 20_000

#: Shortest element of an imported modal model, as a share of the beam's length (a load
#: crossing a shorter one makes the cubic's powers of time overflow).
MIN_ELEMENT_SHARE = 1e-6
#: A real number of either sign within the magnitude bounds.
Bounded = Annotated[Real, Field(ge=-HUGE, le=HUGE)]


class ModalModel(_Model):
    """Modes imported from a finite-element model: values (and optionally slopes) at stations
    along the load path; shapes between stations by cubic Hermite interpolation."""

    stations: list[Real] = Field(
        min_length=2,
        max_length=MAX_MODAL_STATIONS,
        description="Positions along the beam, m, increasing from 0 to `beam.length`.",
    )
    frequencies: list[Positive] = Field(
        min_length=1, max_length=MAX_MODES, description="Natural frequencies, Hz, ascending."
    )
    modal_masses: list[Positive] = Field(
        description="Modal masses (integral of rho A phi^2 for the given shapes), kg."
    )
    damping_ratios: list[Annotated[Real, Field(ge=0.0, lt=1.0)]] = Field(
        description="Modal damping ratios, -."
    )
    shapes: list[list[Bounded]] = Field(
        description="Per mode, its deflection at each station, m per unit modal coordinate."
    )
    slopes: list[list[Bounded]] | None = Field(
        None,
        description="Per mode, its slope at each station, rad per unit modal coordinate; "
        "default: the not-a-knot cubic spline's through the shapes.",
    )

    @field_validator("stations")
    @classmethod
    def _increasing(cls, stations: list[float]) -> list[float]:
        if stations[0] != 0.0:
            raise ValueError(
                f"the first station must be at 0 m (the beam's left end), got {stations[0]!r}"
            )
        shortest = MIN_ELEMENT_SHARE * stations[-1]
        for k in range(1, len(stations)):
            if not stations[k] - stations[k - 1] >= shortest:
                raise ValueError(
                    f"stations[{k}] = {stations[k]!r} m does not increase on stations[{k - 1}] "
                    f"= {stations[k - 1]!r} m by {MIN_ELEMENT_SHARE:g} of the length at least"
                )
        return stations

    @field_validator("frequencies")
    @classmethod
    def _ascending(cls, freqs: list[float]) -> list[float]:
        for k in range(1, len(freqs)):
            if freqs[k] < freqs[k - 1]:
                raise ValueError(
                    f"frequencies[{k}] = {freqs[k]!r} Hz is below frequencies[{k - 1}] = "
                    f"{freqs[k - 1]!r} Hz; give the modes in ascending order"
                )
        return freqs

    @field_validator("modal_masses", "damping_ratios")
    @classmethod
    def _per_mode(cls, values: list[float], info: ValidationInfo) -> list[float]:
        freqs = info.data.get("frequencies")
        if freqs is not None and len(values) != len(freqs):
            raise ValueError(f"{len(values)} values; give one per mode ({len(freqs)} frequencies)")
        return values

    @field_validator("shapes", "slopes")
    @classmethod
    def _table(
        cls, rows: list[list[float]] | None, info: ValidationInfo
    ) -> list[list[float]] | None:
        freqs, stations = info.data.get("frequencies"), info.data.get("stations")
        if rows is None or freqs is None or stations is None:
            return rows
        name = info.field_name
        if len(rows) != len(freqs):
            raise ValueError(f"{len(rows)} rows; give one per mode ({len(freqs)} frequencies)")
        for m, row in enumerate(rows):
            if len(row) != len(stations):
                raise ValueError(
                    f"{name}[{m}] has {len(row)} values; give one per station ({len(stations)})"
                )
        return rows

    @property
    def count(self) -> int:
        """Number of modes."""
        return len(self.frequencies)


class Range(_Model):
    """A closed interval of one input, ``min < max`` (in the input's unit): `simulate`
    reports the envelope of every peak over it."""

    min: Real
    max: Real

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if not self.min < self.max:
            raise ValueError(f"`min` ({self.min!r}) must be below `max` ({self.max!r})")
        return self


def _positive_range(value: float | Range) -> float | Range:
    if isinstance(value, Range):
        if value.min <= 0.0:
            raise ValueError(f"the range must lie above 0, got `min` = {value.min!r}")
        _magnitude(value.min)
        _magnitude(value.max)
    return value


def _range_or_value(value: object) -> str:
    return "(range)" if isinstance(value, dict | Range) else "(value)"


#: A positive input, or a positive `Range` of it. (Union members are tagged in parentheses,
#: which error locations leave out: `service.fields.field_error`.)
Ranged = Annotated[
    Annotated[Positive, Tag("(value)")] | Annotated[Range, Tag("(range)")],
    Discriminator(_range_or_value),
    AfterValidator(_positive_range),
]
#: A real input, or a `Range` of it.
RealOrRange = Annotated[
    Annotated[Real, Tag("(value)")] | Annotated[Range, Tag("(range)")],
    Discriminator(_range_or_value),
]


def lowest(value: float | Range) -> float:
    """`value`, or its range's low end."""
    return value.min if isinstance(value, Range) else value


def highest(value: float | Range) -> float:
    """`value`, or its range's high end."""
    return value.max if isinstance(value, Range) else value


def fixed(value: float | Range) -> float:
    """`value`, which must not be a range (the solver takes a scenario at one point of its
    ranges: `Scenario.at`)."""
    if isinstance(value, Range):
        raise ValueError("a ranged input: take the scenario at one point (Scenario.at)")
    return value


class PointLoad(NamedTuple):
    """One axle as the solver sees it: a point mass crossing at constant speed."""

    mass: float  # kg
    speed: float  # m/s
    entry_time: float  # s, when it enters at x = 0


class MovingLoad(_Model):
    """A load crossing the beam at constant speed, from x = 0 to x = l."""

    mass: Ranged = Field(description="Mass M, kg (or a range).")
    speed: Ranged = Field(description="Speed v, m/s (or a range).")
    entry_time: NonNegative = Field(0.0, description="Time the load enters at x = 0, s.")

    def point_loads(self, gravity: float) -> list[PointLoad]:
        """The point loads it is made of (here: itself), under `gravity` (m/s^2)."""
        return [PointLoad(fixed(self.mass), fixed(self.speed), self.entry_time)]


class Axle(_Model):
    """One axle of a train."""

    offset: NonNegative = Field(description="Distance behind the train's first axle, m.")
    mass: Positive = Field(description="Mass on the axle, kg.")


def _train_axles(
    offsets: Sequence[tuple[float, float]], speed: float, entry_time: float
) -> list[PointLoad]:
    """Point loads of axles ``(offset m, mass kg)`` moving together at `speed` (m/s), the
    first entering at `entry_time` (s)."""
    return [PointLoad(m, speed, entry_time + x / speed) for x, m in offsets]


class Train(_Model):
    """Axles at fixed distances moving together at one speed."""

    axles: list[Axle] = Field(min_length=1, max_length=MAX_AXLES)
    speed: Ranged = Field(description="Speed v, m/s (or a range).")
    entry_time: NonNegative = Field(0.0, description="Time the first axle enters, s.")

    @field_validator("axles")
    @classmethod
    def _first(cls, axles: list[Axle]) -> list[Axle]:
        if axles[0].offset != 0.0:
            raise ValueError(f"the first axle's offset must be 0 m, got {axles[0].offset!r}")
        for i in range(1, len(axles)):
            if axles[i].offset < axles[i - 1].offset:
                raise ValueError(f"axles[{i}].offset: offsets must not decrease")
        return axles

    def point_loads(self, gravity: float) -> list[PointLoad]:
        return _train_axles(
            [(a.offset, a.mass) for a in self.axles], fixed(self.speed), self.entry_time
        )


class TrainPreset(_Model):
    """A named train: HSLM-A1 ... HSLM-A10 of EN 1991-2 Annex E (point forces P; the axle
    masses are P / g)."""

    preset: Preset = Field(description="HSLM-A1 ... HSLM-A10.")
    speed: Ranged = Field(description="Speed v, m/s (or a range).")
    entry_time: NonNegative = Field(0.0, description="Time the first axle enters, s.")

    def point_loads(self, gravity: float) -> list[PointLoad]:
        layout = [(x, force / gravity) for x, force in hslm_axles(self.preset)]
        return _train_axles(layout, fixed(self.speed), self.entry_time)


class Trolley(_Model):
    """A two-wheel crane trolley: its mass on two wheels `wheelbase` apart, half on each."""

    wheelbase: Positive = Field(description="Distance between the wheels, m.")
    mass: Ranged = Field(description="Trolley mass with its payload, kg (or a range).")
    speed: Ranged = Field(description="Speed v, m/s (or a range).")
    entry_time: NonNegative = Field(0.0, description="Time the first wheel enters, s.")

    def point_loads(self, gravity: float) -> list[PointLoad]:
        half = fixed(self.mass) / 2
        return _train_axles(
            [(0.0, half), (self.wheelbase, half)], fixed(self.speed), self.entry_time
        )


def _kind(value: object) -> str:
    """Which kind of load a JSON object or model is, by its distinguishing key."""
    if isinstance(value, dict):
        for key, kind in (("axles", Train), ("preset", TrainPreset), ("wheelbase", Trolley)):
            if key in value:
                return _KINDS[kind]
        return _KINDS[MovingLoad]
    return _KINDS.get(type(value), _KINDS[MovingLoad])


_KINDS: dict[type, str] = {
    MovingLoad: "(load)",
    Train: "(train)",
    TrainPreset: "(preset)",
    Trolley: "(trolley)",
}


#: A moving load: one point load, a train of axles, a named train or a crane trolley.
Load = Annotated[
    Annotated[MovingLoad, Tag("(load)")]
    | Annotated[Train, Tag("(train)")]
    | Annotated[TrainPreset, Tag("(preset)")]
    | Annotated[Trolley, Tag("(trolley)")],
    Discriminator(_kind),
]


class Absorber(_Model):
    """Dynamic vibration absorber mounted on a subsystem."""

    mass: Positive = Field(description="Absorber mass MA, kg.")
    stiffness: Positive = Field(description="Absorber stiffness KA, N/m.")
    damping: NonNegative = Field(description="Absorber damping CA, N s/m.")


class BeamAbsorber(_Model):
    """Tuned mass damper on the beam itself: a mass on a spring and damper at `position`,
    coupled both ways by nature (its force acts on the beam whatever `coupling` says)."""

    position: Real = Field(description="Where along the beam, m.")
    mass: Positive = Field(description="Absorber mass, kg.")
    stiffness: Positive = Field(description="Absorber stiffness, N/m.")
    damping: NonNegative = Field(description="Absorber damping, N s/m.")


class Subsystem(_Model):
    """Mass-spring-damper mounted on the beam at `position` or riding on load `on_load`."""

    mass: Positive = Field(description="Subsystem mass M1, kg.")
    stiffness: Positive = Field(description="Mount stiffness K1, N/m.")
    damping: NonNegative = Field(description="Mount damping C1, N s/m.")
    position: RealOrRange | None = Field(
        None, description="Mount position along the beam, m (or a range)."
    )
    on_load: Integer | None = Field(None, description="Index of the load the subsystem rides on.")
    absorber: Absorber | None = Field(None, description="Its absorber (the one-absorber spelling).")
    absorbers: list[Absorber] | None = Field(
        None,
        max_length=MAX_ABSORBERS,
        description="Several absorbers on the subsystem, each on its own spring and damper "
        "(give this or `absorber`; one item is the same as `absorber`).",
    )

    @property
    def mount(self) -> float | None:
        """Where it is mounted, m (None: it rides on a load); not a range."""
        return None if self.position is None else fixed(self.position)

    @property
    def fitted(self) -> list[Absorber]:
        """Every absorber on the subsystem, in order (`absorber` or `absorbers`)."""
        if self.absorbers is not None:
            return list(self.absorbers)
        return [] if self.absorber is None else [self.absorber]

    @model_validator(mode="after")
    def _one_mount(self) -> Subsystem:
        if (self.position is None) == (self.on_load is None):
            raise ValueError("give exactly one of `position` and `on_load`")
        return self

    @field_validator("absorbers")
    @classmethod
    def _one_spelling(
        cls, absorbers: list[Absorber] | None, info: ValidationInfo
    ) -> list[Absorber] | None:
        if absorbers is not None and info.data.get("absorber") is not None:
            raise ValueError("give `absorber` (one) or `absorbers` (a list), not both")
        return absorbers

    @model_validator(mode="before")
    @classmethod
    def _one_is_absorber(cls, data: Any) -> Any:
        # one spelling per meaning: a list of one is `absorber`, an empty list none
        if isinstance(data, dict) and data.get("absorber") is None:
            many = data.get("absorbers")
            if isinstance(many, list | tuple) and len(many) <= 1:
                data = {**data, "absorbers": None, "absorber": many[0] if many else None}
        return data


class Scenario(_Model):
    """One simulation: a beam, its loads and the subsystems on it."""

    beam: Beam
    modal_model: ModalModel | None = Field(
        None,
        description="Imported modes replacing the beam's analytic ones (the beam then gives "
        "the load path's `length`; its other fields are not used by the modes).",
    )
    loads: list[Load] = Field(
        min_length=1,
        max_length=MAX_LOADS,
        description="Point loads, trains of axles, named trains (HSLM-A1 ... A10) or crane "
        "trolleys; at most 200 axles in all.",
    )
    load_model: LoadModel = Field(
        LoadModel.moving_mass,
        description="moving_mass (default: the complete model), linear_inertia (the paper's "
        "approximation) or moving_force.",
    )
    coupling: Coupling = Coupling.one_way
    subsystems: list[Subsystem] = Field(
        default_factory=list,
        max_length=MAX_SUBSYSTEMS,
        description="Subsystems on the beam or riding on loads; may be empty (the beam alone).",
    )
    stations: list[Real] = Field(
        default_factory=list,
        max_length=MAX_STATIONS,
        description="Points along the beam, m, where its deflection and acceleration peaks "
        "are reported.",
    )
    beam_absorbers: list[BeamAbsorber] = Field(
        default_factory=list,
        max_length=MAX_SUBSYSTEMS,
        description="Tuned mass dampers on the beam; each reports its stroke (its mass's "
        "displacement less the beam's under it).",
    )
    duration: Real | None = Field(
        None,
        gt=0.0,
        le=MAX_DURATION,
        description="Simulated window from t = 0, s; default: until the last load has left.",
    )
    modes: Annotated[Integer, Field(ge=1, le=MAX_MODES)] | Literal["auto"] = Field(
        20,
        description='Number of beam modes, or "auto": doubled from 10 until no reported '
        "peak changes by more than `modes_rtol`.",
    )
    modes_rtol: Real = Field(
        1e-6,
        gt=0.0,
        lt=1.0,
        description='With modes "auto": the largest relative change of a peak accepted, -.',
    )
    gravity: Positive = Field(9.81, description="Gravitational acceleration g, m/s^2.")
    static_correction: bool = Field(
        False,
        description="Add the static deflection of the modes left out at every point force "
        "(loads, mounts, beam absorbers): the residual flexibility, so that few modes give "
        "the converged deflections, relative displacements and strokes (accelerations stay "
        "the kept modes').",
    )
    _cache: dict[str, Any] = PrivateAttr(default_factory=dict)

    @model_validator(mode="after")
    def _few_ranges(self) -> Scenario:
        ranges = self.ranges
        if len(ranges) > MAX_RANGES:
            raise ValueError(
                f"{ranges[MAX_RANGES][0]}: at most {MAX_RANGES} ranges per scenario (the "
                f"others are {', '.join(n for n, _ in ranges[:MAX_RANGES])})"
            )
        return self

    @field_validator("modal_model")
    @classmethod
    def _replaces(cls, model: ModalModel | None, info: ValidationInfo) -> ModalModel | None:
        beam = info.data.get("beam")
        if model is None or beam is None:
            return model
        if beam.spans is not None or beam.supports != ("pinned", "pinned"):
            raise ValueError(
                "the modal model replaces the beam's analytic modes: leave out `beam.spans` "
                "and `beam.supports` (the model's shapes hold its supports)"
            )
        end = model.stations[-1]
        if abs(end - beam.length) > 1e-9 * beam.length:
            raise ValueError(
                f"the last station {end!r} m must be the beam's right end, `beam.length` = "
                f"{beam.length!r} m (the load path)"
            )
        return model

    @field_validator("loads")
    @classmethod
    def _crossings(cls, loads: list[Load], info: ValidationInfo) -> list[Load]:
        beam = info.data.get("beam")
        count = _axle_total(loads)
        if count > MAX_AXLES:
            raise ValueError(f"the loads have {count} axles in all; at most {MAX_AXLES}")
        for i, ld in enumerate(loads):
            crossing = beam.length / highest(ld.speed) if beam is not None else math.inf
            last = ld.entry_time + extent(ld) / highest(ld.speed) + crossing
            if crossing < TIME_RESOLUTION * last:
                raise ValueError(
                    f"loads[{i}]: its crossing of the beam ({crossing:.3g} s) is below "
                    f"{TIME_RESOLUTION:g} of its exit time ({last:.3g} s): "
                    "times that far apart cannot resolve it; enter it earlier"
                )
        model = info.data.get("modal_model")
        if model is not None and len(model.stations) * count > MAX_CROSSINGS:
            raise ValueError(
                f"{count} axles over {len(model.stations)} stations of the modal model "
                f"make more than {MAX_CROSSINGS} element crossings; use fewer stations or loads"
            )
        return loads

    @field_validator("subsystems")
    @classmethod
    def _mounts(cls, subs: list[Subsystem], info: ValidationInfo) -> list[Subsystem]:
        beam, loads = info.data.get("beam"), info.data.get("loads")
        for j, sub in enumerate(subs):
            if sub.position is not None:
                _within(beam, lowest(sub.position), f"subsystems[{j}].position")
                _within(beam, highest(sub.position), f"subsystems[{j}].position")
            if loads is not None and sub.on_load is not None:
                if not 0 <= sub.on_load < len(loads):
                    raise ValueError(
                        f"subsystems[{j}].on_load: {sub.on_load} is not the index of one of "
                        f"the {len(loads)} loads"
                    )
                if not isinstance(loads[sub.on_load], MovingLoad):
                    raise ValueError(
                        f"subsystems[{j}].on_load: load {sub.on_load} is a train or a "
                        "trolley; a subsystem rides on a point load"
                    )
        return subs

    @field_validator("stations")
    @classmethod
    def _on_beam(cls, stations: list[float], info: ValidationInfo) -> list[float]:
        for k, x in enumerate(stations):
            _within(info.data.get("beam"), x, f"stations[{k}]")
        return stations

    @field_validator("beam_absorbers")
    @classmethod
    def _on_the_beam(cls, tmds: list[BeamAbsorber], info: ValidationInfo) -> list[BeamAbsorber]:
        for i, ab in enumerate(tmds):
            _within(info.data.get("beam"), ab.position, f"beam_absorbers[{i}].position")
        return tmds

    @field_validator("duration")
    @classmethod
    def _window(cls, duration: float | None, info: ValidationInfo) -> float | None:
        beam, loads = info.data.get("beam"), info.data.get("loads")
        if duration is None and beam is not None and loads:
            end = _last_exit(beam, loads)
            if end > MAX_DURATION:
                raise ValueError(
                    f"the last load leaves at {end:.6g} s, beyond {MAX_DURATION:.0f} s; "
                    "set a shorter `duration` or faster loads"
                )
        return duration

    @field_validator("static_correction")
    @classmethod
    def _corrected(cls, on: bool, info: ValidationInfo) -> bool:
        if not on:
            return on
        if info.data.get("modal_model") is not None:
            raise ValueError(
                "an imported modal model carries no static flexibility of the modes it leaves "
                'out; export more modes (or use modes "auto") instead'
            )
        if info.data.get("load_model") == LoadModel.moving_mass:
            raise ValueError(
                "the correction is made in the closed form of moving_force and "
                "linear_inertia loads; a moving mass's inertia moves with it (set "
                '`load_model`, or use modes "auto")'
            )
        for j, sub in enumerate(info.data.get("subsystems") or []):
            if sub.on_load is not None:
                raise ValueError(
                    f"subsystems[{j}] rides on a load: the correction takes fixed points "
                    '(mounts, stations, beam absorbers); use modes "auto"'
                )
        return on

    @field_validator("modes", mode="wrap")
    @classmethod
    def _count(cls, value: object, handler: ValidatorFunctionWrapHandler) -> int | str:
        try:
            count: int | str = handler(value)
        except ValidationError:
            raise ValueError(
                f'give an integer from 1 to {MAX_MODES}, or "auto"; got {value!r}'
            ) from None
        return count

    @field_validator("modes")
    @classmethod
    def _work(cls, modes: int | str, info: ValidationInfo) -> int | str:
        beam, loads, subs, tmds = (
            info.data.get(k) for k in ("beam", "loads", "subsystems", "beam_absorbers")
        )
        if beam is None or not loads or subs is None or tmds is None:
            return modes
        if "duration" not in info.data:
            return modes
        end = info.data["duration"] or _last_exit(beam, loads)
        model = info.data.get("modal_model")
        if model is not None and modes != "auto" and int(modes) > model.count:
            raise ValueError(f"{modes} modes asked, but the modal model has {model.count}")
        count = AUTO_MODES if modes == "auto" else int(modes)
        axles = _axle_total(loads)
        work = count * (axles + len(subs) + len(tmds)) * end
        if work > MAX_WORK:
            raise ValueError(
                f"modes x (loads + subsystems) x duration = {work:.3g} mode-seconds exceeds "
                f"{MAX_WORK:.3g}; use fewer modes or a shorter duration"
            )
        return modes

    @property
    def mode_count(self) -> int:
        """The number of modes the solver takes; `solver.front.resolve_modes` turns "auto"
        into a count first."""
        if self.modes == "auto":
            raise ValueError('`modes` "auto": resolve the count first (solver.resolve_modes)')
        if self.modal_model is not None:  # (the default 20 may exceed a model's modes)
            return min(self.modes, self.modal_model.count)
        return self.modes

    @property
    def mode_cap(self) -> int:
        """Most modes "auto" may take: `MAX_MODES`, and the work bound `MAX_WORK`."""
        axles = _axle_total(self.loads)  # (of a ranged scenario too)
        things = axles + len(self.subsystems) + len(self.beam_absorbers)
        per_mode = things * self.window
        cap = max(AUTO_MODES, min(MAX_MODES, int(MAX_WORK / per_mode)))
        return cap if self.modal_model is None else min(cap, self.modal_model.count)

    @property
    def collocated(self) -> bool:
        """Whether the moving-mass collocation covers the scenario: modes ``sin(m pi x / l)``
        (one pinned-pinned span, not imported) and no beam absorbers (else moving_mass runs
        on the time integration)."""
        return self.modal_model is None and self.beam.simply_supported and not self.beam_absorbers

    @property
    def axles(self) -> tuple[PointLoad, ...]:
        """Every point load, trains and trolleys taken apart, in `loads` order (a load's
        axles front first); the solver's view of the loads."""
        hit = self._cache.get("axles")  # (a copy shares the cache: the key is `loads` itself)
        if hit is not None and hit[0] is self.loads and hit[1] == self.gravity:
            return hit[2]
        axles = tuple(a for ld in self.loads for a in ld.point_loads(self.gravity))
        self._cache["axles"] = (self.loads, self.gravity, axles)
        return axles

    def riding_axle(self, sub: Subsystem) -> int | None:
        """Index in `axles` of the point load `sub` rides on (None: it is mounted)."""
        if sub.on_load is None:
            return None
        return _axle_total(self.loads[: sub.on_load])

    @property
    def ranges(self) -> list[tuple[str, Range]]:
        """``(field, range)`` of every ranged input, the field named as in an error's
        location (``loads[0].speed``)."""
        out: list[tuple[str, Range]] = []
        for i, ld in enumerate(self.loads):
            for name in ("mass", "speed"):
                value = getattr(ld, name, None)
                if isinstance(value, Range):
                    out.append((f"loads[{i}].{name}", value))
        for j, sub in enumerate(self.subsystems):
            if isinstance(sub.position, Range):
                out.append((f"subsystems[{j}].position", sub.position))
        return out

    def at(self, values: dict[str, float]) -> Scenario:
        """This scenario with each ranged input named in `values` (as `ranges` names it)
        set to its value (no validation: inside its range it keeps the scenario valid)."""
        loads, subs = list(self.loads), list(self.subsystems)
        for name, value in values.items():
            match = re.fullmatch(r"(loads|subsystems)\[(\d+)\]\.(\w+)", name)
            if match is None:
                raise ValueError(f"{name!r} names no ranged input")
            group, index, attr = match[1], int(match[2]), match[3]
            items: list[Any] = loads if group == "loads" else subs
            items[index] = items[index].model_copy(update={attr: value})
        return self.model_copy(update={"loads": loads, "subsystems": subs})

    def with_absorber(self, j: int, absorber: Absorber | None) -> Scenario:
        """This scenario with subsystem j's absorbers replaced by `absorber` alone (None:
        none)."""
        subs = list(self.subsystems)
        subs[j] = subs[j].model_copy(update={"absorber": absorber, "absorbers": None})
        return self.model_copy(update={"subsystems": subs})

    def without_absorbers(self) -> Scenario:
        """This scenario with no absorber on any subsystem."""
        subs = [s.model_copy(update={"absorber": None, "absorbers": None}) for s in self.subsystems]
        return self.model_copy(update={"subsystems": subs})

    @property
    def window(self) -> float:
        """Simulated window, s: `duration`, or the time the last load leaves."""
        if self.duration is not None:
            return self.duration
        return _last_exit(self.beam, self.loads)


def _within(beam: Beam | None, x: float, name: str) -> None:
    """Refuse a point `x` (m), the field `name`, off the beam (unless the beam itself was
    refused)."""
    if beam is not None and not 0.0 <= x <= beam.length:
        raise ValueError(f"{name}: {x} m is outside the beam [0, {beam.length}] m")


def _axle_count(load: Load) -> int:
    """Number of point loads `load` is made of."""
    if isinstance(load, Train):
        return len(load.axles)
    if isinstance(load, TrainPreset):
        return len(hslm_axles(load.preset))
    return 2 if isinstance(load, Trolley) else 1


def _axle_total(loads: Sequence[Load]) -> int:
    """Number of point loads of all `loads`."""
    return sum(_axle_count(ld) for ld in loads)


def extent(load: Load) -> float:
    """Distance from a load's first axle to its last, m."""
    if isinstance(load, Train):
        return load.axles[-1].offset
    if isinstance(load, TrainPreset):
        return hslm_axles(load.preset)[-1][0]
    return load.wheelbase if isinstance(load, Trolley) else 0.0


def _last_exit(beam: Beam, loads: Sequence[Load]) -> float:
    """Time the last axle leaves the beam, s (at the lowest speed of a range)."""
    return max(ld.entry_time + (extent(ld) + beam.length) / lowest(ld.speed) for ld in loads)


class Peak(_Model):
    """Largest absolute value of a history and the time it occurs."""

    value: float = Field(description="max |x(t)| over the window, in the quantity's unit.")
    time: float = Field(description="Time of the peak, s.")
    at: float | None = Field(
        None,
        description="With a range: the ranged input's value where this worst peak occurs, in "
        "its unit; absent otherwise.",
    )


Quantity = Literal[
    "displacement",
    "velocity",
    "acceleration",
    "relative_displacement",
    "absorber_stroke",
    "beam_deflection",
]
QUANTITIES: tuple[str, ...] = get_args(Quantity)
"""Names of the reported subsystem quantities (m, m/s, m/s^2, m, m, m), in output order."""


def unit_of(quantity: str) -> str:
    """SI unit of a reported quantity (a subsystem's, or a station's deflection or
    acceleration; a result field's name, ``stations[0].acceleration``, also)."""
    name = quantity.rsplit(".", 1)[-1]
    return {"velocity": "m/s", "acceleration": "m/s^2"}.get(name, "m")


class SubsystemPeaks(_Model):
    """Peaks of one subsystem's histories."""

    displacement: Peak = Field(description="Absolute displacement X, m.")
    velocity: Peak = Field(description="Absolute velocity X', m/s.")
    acceleration: Peak = Field(description="Absolute acceleration X'', m/s^2.")
    relative_displacement: Peak = Field(description="X - Y, m.")
    absorber_stroke: Peak | None = Field(None, description="XA - X, m; absent without absorber.")
    beam_deflection: Peak = Field(description="Base motion Y, m.")


class AbsorberResult(_Model):
    """The peak stroke of one of a subsystem's absorbers."""

    stroke: Peak = Field(description="XA_i - X, m.")


class SubsystemResult(_Model):
    """Results for one subsystem."""

    natural_frequencies: list[float] = Field(description="Rigid-base natural frequencies, Hz.")
    damping_ratios: list[float] = Field(description="Rigid-base modal damping ratios, -.")
    peaks: SubsystemPeaks
    absorbers: list[AbsorberResult] = Field(
        default_factory=list,
        description="Each absorber's stroke, in order (`peaks.absorber_stroke` is the first's).",
    )


class StationResult(_Model):
    """The beam's peaks at one station."""

    position: float = Field(description="Where along the beam, m.")
    deflection: Peak = Field(description="Beam deflection u(x, t), m.")
    acceleration: Peak = Field(description="Beam acceleration u_tt(x, t), m/s^2.")


class BeamAbsorberResult(_Model):
    """The peak stroke of one beam absorber."""

    position: float = Field(description="Where along the beam, m.")
    stroke: Peak = Field(description="Its mass's displacement less the beam's under it, m.")


class BeamResult(_Model):
    """Results for the beam."""

    natural_frequencies: list[float] = Field(description="Unloaded natural frequencies, Hz.")
    midspan_deflection: Peak = Field(
        description="Deflection at `Beam.midspan` (the middle of the longest span), m."
    )
    stations: list[StationResult] = Field(
        default_factory=list, description="Peaks at the scenario's stations, in their order."
    )


class AbsorberSeries(_Model):
    """Sampled stroke of one of a subsystem's absorbers."""

    stroke: list[float] = Field(description="XA_i - X, m.")


class SubsystemSeries(_Model):
    """Sampled histories of one subsystem."""

    displacement: list[float]
    velocity: list[float]
    acceleration: list[float]
    relative_displacement: list[float]
    absorber_stroke: list[float] | None = None
    beam_deflection: list[float]
    absorbers: list[AbsorberSeries] = Field(
        default_factory=list,
        description="With several absorbers: each one's stroke, in order (the first's is "
        "`absorber_stroke`); empty with one or none.",
    )


class StationSeries(_Model):
    """Sampled histories of the beam at one station."""

    deflection: list[float] = Field(description="u(x, t), m.")
    acceleration: list[float] = Field(description="u_tt(x, t), m/s^2.")


class BeamAbsorberSeries(_Model):
    """Sampled stroke of one beam absorber."""

    stroke: list[float] = Field(description="m.")


class Series(_Model):
    """Histories on `samples` evenly spaced times over the window."""

    time: list[float] = Field(description="Times, s.")
    midspan_deflection: list[float] = Field(description="u at `Beam.midspan`, m.")
    subsystems: list[SubsystemSeries]
    stations: list[StationSeries] = Field(default_factory=list)
    beam_absorbers: list[BeamAbsorberSeries] = Field(default_factory=list)


class SolverInfo(_Model):
    """Which path computed the result."""

    method: Literal["closed_form", "collocation", "time_integration"]
    modes: int
    wall_time: float = Field(description="Wall time of the simulation, s.")
    modes_change: float | None = Field(
        None,
        description='With modes "auto": the largest relative change of a peak at the last '
        "doubling of the modes (within `modes_rtol` unless the cap of modes was reached).",
    )


class Envelope(_Model):
    """How every peak varies over a scenario's range: the curve behind the worst values the
    result reports (each with `Peak.at`)."""

    variable: str = Field(description="The ranged input, e.g. `loads[0].speed`.")
    unit: str = Field(description="Its unit: m/s, kg or m.")
    min: float = Field(description="Low end of the range, in the input's unit.")
    max: float = Field(description="High end of the range.")
    values: list[float] = Field(description="Where the peaks were computed, ascending.")
    peaks: dict[str, list[float]] = Field(
        description="Per peak, named by its place in the result (`subsystems[0].acceleration`, "
        "`beam.midspan_deflection`, ...), its value at each of `values`."
    )
    converged: bool = Field(
        description="Whether the search met its bound (no peak between the points computed "
        "can exceed a reported worst by more than `solver.envelope.ENVELOPE_RTOL` of it) "
        "within its evaluations."
    )


class SimulationResult(_Model):
    """Response of a scenario."""

    duration: float = Field(description="Simulated window, s.")
    beam: BeamResult
    subsystems: list[SubsystemResult]
    beam_absorbers: list[BeamAbsorberResult] = Field(
        default_factory=list, description="Per beam absorber, its peak stroke."
    )
    series: Series | None = None
    envelope: Envelope | None = Field(
        None, description="With a range: the peaks along it; the peaks above are the worst."
    )
    solver: SolverInfo
