"""Every key of a problem file: what it means, its unit, its default and the values it may take.

Meanings and quantities are :data:`ENTRIES`; defaults come from the sections' dataclasses and
ranges from :data:`~casadi_shock.problem.sections.LIMITS`, so that the references say what the
checks do.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from casadi_shock.physics.published import COMBINATIONS
from casadi_shock.problem import units
from casadi_shock.problem.keys import DEFAULTS_TO
from casadi_shock.problem.problem import SECTION_KINDS
from casadi_shock.problem.sections import LIMITS, Reefing


@dataclass(frozen=True)
class Entry:
    """One key of a problem file.

    Attributes
    ----------
    key
        Dotted: ``section.name`` (``reefing.N.name`` in a file for line N), or a top-level name.
    meaning
        What it is, with the report's symbol.
    quantity
        The kind of quantity of a number (:data:`~casadi_shock.problem.units.QUANTITIES`); None
        for text, true/false, a choice or a list.
    system
        "imperial" or "SI" for the keys of one unit system only (weights, masses); else None.
    kind
        "number", "text", "choice", "boolean" or "coefficients" (a list of numbers, ascending
        powers of T).
    """

    key: str
    meaning: str
    quantity: str | None = None
    system: str | None = None
    kind: str = "number"


ENTRIES: tuple[Entry, ...] = (
    Entry("name", "the problem's name, printed with its results", kind="text"),
    Entry("units", 'the unit system: "imperial" (ft, lbf, slug, s) or "SI" (m, kg, N, s)', kind="choice"),
    Entry("parachute.diameter", "D_o, the canopy's nominal diameter", "length"),
    Entry("parachute.line_length", "L_s, suspension lines from skirt to confluence point", "length"),
    Entry("parachute.weight", "the parachute's weight, m_p g", "force", "imperial"),
    Entry("parachute.suspension_weight", "the suspension system's weight, m_ss g", "force", "imperial"),
    Entry("parachute.mass", "the parachute's mass, m_p", "mass", "SI"),
    Entry("parachute.suspension_mass", "the suspension system's mass, m_ss", "mass", "SI"),
    Entry("load.weight", "W_s, the suspended load's weight", "force", "imperial"),
    Entry("load.mass", "m_s, the suspended load's mass", "mass", "SI"),
    Entry("load.drag_area", "(C_D S)_s, the load's own drag area", "area"),
    Entry(
        "load.tethered", "the canopy held in a stream of constant speed v_s (a wind tunnel)", kind="boolean"
    ),
    Entry("deployment.velocity", "v_s, the speed at snatch", "speed"),
    Entry("deployment.angle", "theta_s, the path at snatch from the downward vertical (90: level)", "angle"),
    Entry("deployment.altitude", "the altitude at snatch: the standard atmosphere's density there", "length"),
    Entry("deployment.density", "rho, the air's density (in place of an altitude)", "density"),
    Entry("deployment.until", "the time after snatch that the solve runs on to, past full inflation", "time"),
    Entry(
        "inflation.combination",
        "one of the report's combinations of area and inflow functions",
        kind="choice",
    ),
    Entry("inflation.area", "a(T) = S_p/S_o, the projected-area function", kind="coefficients"),
    Entry("inflation.inflow", "b(T) = v_in*/v, the inflow function (used for T >= T_0)", kind="coefficients"),
    Entry("reefing.line_length", "L_r, the circumference the reefing line allows the skirt", "length"),
    Entry("reefing.area_ratio", "k_r, the steady reefed S_p/S_o", "number"),
    Entry("reefing.cutter_time", "t_c, when the cutters release the line, after snatch", "time"),
    Entry("reefing.area", "a_i(T) of the stage that ends at this line", kind="coefficients"),
    Entry("reefing.inflow", "b_i(T) of the stage that ends at this line", kind="coefficients"),
    Entry("model.drag_coefficient", "C_Dp, the drag coefficient on the projected area", "number"),
    Entry("model.steady_area_ratio", "k = S_pmax/S_o, the steady projected-area ratio", "number"),
    Entry("model.initial_drag_fraction", "(C_D S)_i as a share of C_Dp S_pmax (Eq 29)", "number"),
    Entry("model.drag_only_until", "T_0, the end of the drag-only period", "number"),
    Entry("measured.max_force", "the test's F_max, for comparison and plots", "force"),
    Entry("measured.filling_time", "the test's t_f, for comparison and plots", "time"),
)
#: The entries by key.
BY_KEY = {entry.key: entry for entry in ENTRIES}
#: The sections of a file in the order of :data:`ENTRIES` ("" for the top-level keys).
SECTIONS = tuple(dict.fromkeys(entry.key.rpartition(".")[0] for entry in ENTRIES))
#: Each section's class.
_CLASSES = {**SECTION_KINDS, "reefing": Reefing}


def _field(key: str) -> dataclasses.Field | None:
    section, _, name = key.rpartition(".")
    if section not in _CLASSES:
        return None
    return {f.name: f for f in dataclasses.fields(_CLASSES[section])}.get(name)


def required(key: str) -> bool:
    """Whether a file must give the key (a load's weight or mass: unless it is tethered)."""
    found = _field(key)
    if key in ("load.weight", "load.mass"):
        return True
    return found is not None and found.default is dataclasses.MISSING


def default(key: str) -> str:
    """The key's default, as text ("" where it must be given)."""
    if key == "units":
        return "imperial"
    if key == "name" or required(key):
        return ""
    if key in DEFAULTS_TO:
        return f"= {DEFAULTS_TO[key]}"
    if key in ("deployment.altitude", "deployment.density"):
        return "none: give altitude or density"
    if key == "inflation.combination":
        return "none: then both area and inflow"
    if key in ("inflation.area", "inflation.inflow"):
        return "the combination's"
    if key in ("reefing.area", "reefing.inflow"):
        return "derived from [inflation]'s functions"
    found = _field(key)
    value = None if found is None else found.default
    if value is None and key.endswith(("weight", "mass")):
        return "0"
    if isinstance(value, bool):
        return str(value).lower()
    if value is None or value is dataclasses.MISSING:
        return "none"
    return f"{value:g}"


def values(key: str) -> str:
    """The values the key may take, as text, from :data:`LIMITS` or its kind."""
    if key == "units":
        return '"imperial" or "SI"'
    if key == "inflation.combination":
        return ", ".join(map(str, sorted(COMBINATIONS)))
    if key == "deployment.altitude":
        return "within the standard atmosphere (-5,000 to 81,020 m)"
    entry = BY_KEY[key]
    if entry.kind != "number":
        return {"text": "text", "boolean": "true or false", "coefficients": "a list of numbers"}[entry.kind]
    limits = LIMITS.get(key, {})
    low = ("(", limits["above"]) if "above" in limits else ("[", limits.get("minimum"))
    high = (")", limits["below"]) if "below" in limits else ("]", limits.get("maximum"))
    if low[1] is None and high[1] is None:
        return "any number"
    if high[1] is None:
        return f"> {low[1]:g}" if low[0] == "(" else f">= {low[1]:g}"
    if low[1] is None:
        return f"< {high[1]:g}" if high[0] == ")" else f"<= {high[1]:g}"
    return f"{low[0]}{low[1]:g}, {high[1]:g}{high[0]}"


def rows(system: str | None = None) -> list[dict[str, str]]:
    """Every key with its meaning, unit (in ``system``; both where None), default and values;
    a key of the other unit system is left out."""
    out = []
    for entry in ENTRIES:
        if system is not None and entry.system not in (None, system):
            continue
        if entry.quantity is None:
            unit = ""
        elif system is None and entry.system is None:
            unit = " or ".join(dict.fromkeys(units.QUANTITIES[entry.quantity]))
        else:
            unit = units.unit(entry.quantity, system or entry.system)
        out.append(
            {
                "key": entry.key,
                "meaning": entry.meaning,
                "unit": unit,
                "default": default(entry.key),
                "values": values(entry.key),
                "system": entry.system or "",
            }
        )
    return out


def input_unit(key: str, system: str) -> str:
    """The unit of an input by its dotted key (``reefing.N.name`` as ``reefing.name``; a
    polynomial's coefficient ``inflation.area.K`` is dimensionless)."""
    parts = key.split(".")
    if parts[0] == "reefing" and len(parts) > 2:
        parts = [parts[0], *parts[2:]]
    if len(parts) == 3 and parts[1] in ("area", "inflow"):
        return "1"
    entry = BY_KEY.get(".".join(parts))
    if entry is None or entry.quantity is None:
        raise KeyError(key)
    return units.unit(entry.quantity, system)


def given(problem, key: str) -> str:
    """The key's value in a problem, as text ("" where it is not set; a reefing key's value of
    every line)."""
    section, _, name = key.rpartition(".")
    if not section:
        return str(getattr(problem, key))
    if section == "reefing":
        return ", ".join(_text(getattr(line, name)) for line in problem.reefing)
    return _text(getattr(getattr(problem, section), name))


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)
