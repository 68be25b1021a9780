"""A problem: the numbers of one parachute, load and deployment, checked on construction and
converted to the model's units by :meth:`Problem.parameters`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.parameters import Parameters
from casadi_shock.physics.stages import Line, Structure, staged_vector
from casadi_shock.problem import keys, units
from casadi_shock.problem.checks import check_parameters, check_stages, taut_at_start
from casadi_shock.problem.sections import (
    LIMITS,
    Deployment,
    Inflation,
    Load,
    Measured,
    ModelConstants,
    Parachute,
    Reefing,
    within,
)

#: The class of each section of a problem.
SECTION_KINDS = {
    "parachute": Parachute,
    "load": Load,
    "deployment": Deployment,
    "inflation": Inflation,
    "model": ModelConstants,
    "measured": Measured,
}


@dataclass(frozen=True)
class Problem:
    """One case: parachute, load, deployment, inflation functions and the model's constants.

    Every value is checked on construction; bad input raises :class:`ProblemError` naming the
    problem-file key. ``reefing`` holds the reefing lines in the order they are cut (none: an
    unreefed opening, the report's model).
    """

    parachute: Parachute
    load: Load
    deployment: Deployment
    inflation: Inflation
    model: ModelConstants = field(default_factory=ModelConstants)
    measured: Measured = field(default_factory=Measured)
    name: str = ""
    units: str = "imperial"
    reefing: tuple[Reefing, ...] = ()
    #: Plausible ranges of the inputs the test's record does not give, (dotted key, low, high):
    #: the bands of ``table1 --bands``.
    ranges: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ProblemError(f"name must be a string, got {self.name!r}")
        if not isinstance(self.units, str) or self.units not in units.GRAVITY:
            raise ProblemError(f"units must be 'imperial' or 'SI', got {self.units!r}")
        for name, kind in SECTION_KINDS.items():
            if not isinstance(getattr(self, name), kind):
                raise TypeError(
                    f"{name}: expected a {kind.__name__}, got {type(getattr(self, name)).__name__}"
                )
        self._check_values()
        self._check_ranges()

    def _check_values(self) -> None:
        """The checks a changed input's value can fail, and the model's parameters made."""
        self._check_units()
        params = self._parameters()
        object.__setattr__(self, "_checked_parameters", params)  # frozen: set once, here
        check_parameters(params)
        if self.reefing:
            self._check_reefing()
            check_stages(self.structure(), self.staged_vector())
            until, last = self.deployment.until, self.reefing[-1].cutter_time
            if until is not None and not until > last:
                raise ProblemError(
                    f"deployment.until: {until:g} s is before the last cutters fire, at {last:g} s"
                )

    def _with_sections(self, **sections) -> Problem:
        """The problem with some sections replaced by others of the same inputs with other values
        (for :func:`~casadi_shock.problem.keys.with_values`), checked but for its name, units and
        ranges, which changed values leave valid."""
        changed = object.__new__(Problem)
        changed.__dict__.update(self.__dict__, **sections)
        changed._check_values()
        return changed

    def _check_ranges(self) -> None:
        if not self.ranges:  # nothing to check, and no input keys to make
            return
        known = keys.input_key_set(self)
        for entry in self.ranges:
            if not (isinstance(entry, tuple) and len(entry) == 3):
                raise ProblemError(f"ranges must hold (key, low, high) entries, got {entry!r}")
            key, low, high = entry
            if key not in known:
                raise ProblemError(f"ranges.{key}: not an input of this problem")
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)) or not (
                math.isfinite(low) and math.isfinite(high) and low < high
            ):
                raise ProblemError(
                    f"ranges.{key} must be [low, high] with low < high, got [{low!r}, {high!r}]"
                )
            section, *_, name = key.split(".")  # reefing.N.<name>'s limits are reefing.<name>'s
            limits = f"{section}.{name}"
            if limits in LIMITS and not within(limits, np.array([float(low), float(high)])).all():
                raise ProblemError(
                    f"ranges.{key}: [{low:g}, {high:g}] reaches beyond the values {key} may take"
                )

    def _check_reefing(self) -> None:
        if not isinstance(self.reefing, tuple) or not all(isinstance(r, Reefing) for r in self.reefing):
            raise ProblemError("reefing must be a list of [[reefing]] tables")
        # Without a combination, [inflation]'s functions are the last stage's own, and every
        # stage must give its own.
        own = self.inflation.combination is None
        previous_area, previous_time = 0.0, 0.0
        k = self.model.steady_area_ratio
        for i, line in enumerate(self.reefing, start=1):
            if own and (line.area is None or line.inflow is None):
                raise ProblemError(
                    f"reefing.{i}: give the stage's area and inflow (with no combination in"
                    " [inflation] there is nothing to derive them from)"
                )
            if not previous_area < line.area_ratio < k:
                raise ProblemError(
                    f"reefing.{i}.area_ratio: the area ratios must increase from line to line and"
                    f" stay below model.steady_area_ratio = {k:g}, got {line.area_ratio:g}"
                )
            if not line.cutter_time > previous_time:
                raise ProblemError(
                    f"reefing.{i}.cutter_time: the cutters must fire one line after the other,"
                    f" got {line.cutter_time:g} s after {previous_time:g} s"
                )
            previous_area, previous_time = line.area_ratio, line.cutter_time

    @property
    def chained(self) -> bool:
        """Is the opening more than the report's two phases: reefed, or run on past full inflation?"""
        return bool(self.reefing) or self.deployment.until is not None

    def structure(self) -> Structure | None:
        """The chain of a reefed problem or of one run on past full inflation (``deployment.until``);
        None for the report's opening."""
        after = self.deployment.until is not None
        if not self.reefing:
            params = self.parameters()
            return (
                Structure.unreefed(params.n_coefficients(), bool(self.load.tethered), after)
                if after
                else None
            )
        params = self.parameters()
        n = max(
            params.n_coefficients(),
            *(len(c) for line in self.reefing for c in (line.area or (), line.inflow or ())),
        )
        structure = Structure(
            n_coefficients=n,
            given=tuple((line.area is not None, line.inflow is not None) for line in self.reefing),
            final_given=self.inflation.combination is None,
            tethered=bool(self.load.tethered),
            after=after,
        )
        vector = staged_vector(params, self.lines(), n, self.deployment.until)
        return dataclasses.replace(structure, taut_at_start=taut_at_start(structure, vector))

    def lines(self) -> tuple[Line, ...]:
        """The reefing lines in the model's units (the problem's length unit and seconds)."""
        return tuple(Line(r.line_length, r.area_ratio, r.cutter_time, r.area, r.inflow) for r in self.reefing)

    def staged_vector(self) -> np.ndarray:
        """The staged parameter vector of a chained problem (:mod:`casadi_shock.physics.stages`)."""
        n = self.structure().n_coefficients
        return staged_vector(self.parameters(), self.lines(), n, self.deployment.until)

    def with_until(self, until: float | None) -> Problem:
        """The same case run on past full inflation to ``until`` s after snatch (None: to full
        inflation only)."""
        return dataclasses.replace(self, deployment=dataclasses.replace(self.deployment, until=until))

    def _check_units(self) -> None:
        given = units.mass_word(self.units)
        other = "mass" if given == "weight" else "weight"
        for section, names in (("parachute", ("", "suspension_")), ("load", ("",))):
            for prefix in names:
                if getattr(getattr(self, section), prefix + other) is not None:
                    raise ProblemError(f"{section}.{prefix}{other}: {_unit_hint(self.units)}")
        if getattr(self.load, given) is None and not self.load.tethered:
            raise ProblemError(f"missing key load.{given}")

    def parameters(self) -> Parameters:
        """The model's numbers in consistent units (masses, angle in radians, density)."""
        return self._checked_parameters

    def _parameters(self) -> Parameters:
        scalars = keys.scalar_values(self)  # the keys are the problem's own: not checked again
        area, inflow = self.inflation.polynomials()
        return Parameters(
            **scalars,
            gravity=units.GRAVITY[self.units],
            area=area,
            inflow=inflow,
            tethered=float(self.load.tethered),
        )

    def density(self) -> float:
        """rho: as given, or the ICAO standard atmosphere's at the deployment altitude."""
        return self.parameters().density

    def altitude_in_metres(self, altitude: float) -> float:
        """An altitude in this problem's length unit, in metres."""
        return units.metres(altitude, self.units)

    def value(self, key: str) -> float:
        """The input named by a dotted problem-file key (``inflation.area.K`` for a coefficient);
        an unset weight or mass is 0, an unset line length the diameter."""
        return keys.value(self, key)

    def with_value(self, key: str, value: float) -> Problem:
        """The same case with one input, named by its dotted key, set to ``value`` (checked)."""
        return self.with_values({key: value})

    def with_values(self, changes: dict[str, float]) -> Problem:
        """The same case with inputs named by dotted keys changed, checked once for all."""
        return keys.with_values(self, changes)

    def with_combination(self, combination: int) -> Problem:
        """The same case with a published combination's area and inflow functions (a reefed
        problem's stages then take their defaults from it)."""
        reefing = tuple(dataclasses.replace(r, area=None, inflow=None) for r in self.reefing)
        return dataclasses.replace(self, inflation=Inflation(combination=combination), reefing=reefing)

    def with_polynomials(
        self, area: tuple[float, ...] | None = None, inflow: tuple[float, ...] | None = None
    ) -> Problem:
        """The same case with explicit area and/or inflow coefficients in place of its own (a
        reefed problem keeps its combination: its stages' defaults then derive from these)."""
        own_area, own_inflow = self.inflation.polynomials()
        chosen = Inflation(
            combination=self.inflation.combination if self.reefing else None,
            area=tuple(own_area if area is None else area),
            inflow=tuple(own_inflow if inflow is None else inflow),
        )
        return dataclasses.replace(self, inflation=chosen)


def _unit_hint(system: str) -> str:
    """What to do about a key of the other unit system."""
    if system == "imperial":
        return (
            'masses are given in SI problems, and this problem is imperial (the default): add units = "SI"'
            " at the top of the file, or give weights in lbf"
        )
    return (
        'weights are given in imperial problems, and this one is SI: remove units = "SI",'
        " or give masses in kg"
    )
