"""A commented template of a problem file (``casadi-shock init``), made from the catalogue of
keys so that it names every key with its meaning, unit, default and values."""

from __future__ import annotations

from casadi_shock.problem import catalogue

#: The template's case, by unit system: a 64 ft G-12D cargo canopy with 2200 lb, and a 19.5 m
#: canopy with 1000 kg; the keys a file must give, and the altitude.
CASES = {
    "imperial": {
        "name": '"G-12D, 64 ft, 2200 lb, 205 ft/s (a template: edit it)"',
        "parachute.diameter": "64.0",
        "load.weight": "2200.0",
        "deployment.velocity": "205.0",
        "deployment.altitude": "1000.0",
        "inflation.combination": "11",
    },
    "SI": {
        "name": '"19.5 m canopy, 1000 kg, 62.5 m/s (a template: edit it)"',
        "parachute.diameter": "19.5",
        "load.mass": "1000.0",
        "deployment.velocity": "62.5",
        "deployment.altitude": "1500.0",
        "inflation.combination": "11",
    },
}
#: What a commented-out key shows where its default is not a number to copy.
EXAMPLES = {
    "deployment.density": {"imperial": "0.00231", "SI": "1.058"},
    "deployment.until": "5.0",
    "measured.max_force": {"imperial": "6356.0", "SI": "28000.0"},
    "measured.filling_time": "2.94",
    "reefing.line_length": {"imperial": "50.0", "SI": "15.0"},
    "reefing.area_ratio": "0.10",
    "reefing.cutter_time": "6.0",
}


def template(system: str) -> str:
    """A problem file in ``system`` ("imperial" or "SI") that solves as it is: the required keys
    set to the template's case, every other commented out, each under its catalogue entry."""
    case = CASES[system]
    lines = [
        "# A casadi-shock problem file: one parachute, load and deployment.",
        "# `casadi-shock keys` lists every key; `casadi-shock solve THIS-FILE` solves it.",
        "# Uncomment a key to set it.",
    ]
    section = None
    for row in catalogue.rows(system):
        key = row["key"]
        where, _, name = key.rpartition(".")
        if where != section:
            section = where
            header = {"": None, "reefing": "# [[reefing]]   (one table per reefing line, cut in this order)"}
            lines += ["", header.get(where, f"[{where}]")]
        unit = f" [{row['unit']}]" if row["unit"] not in ("", "1") else ""
        default = f"; default {row['default']}" if row["default"] else ""
        lines.append(f"# {row['meaning']}{unit}: {row['values']}{default}")
        if key == "units":
            lines.append(f'units = "{system}"')
        elif key in case:
            lines.append(f"{name} = {case[key]}")
        elif where == "reefing" or row["unit"] == "" and row["values"] == "a list of numbers":
            value = _example(key, row["default"], system) if row["values"] != "a list of numbers" else ""
            placeholder = "[b0, b1, b2, ...]" if name == "inflow" else "[a0, a1, a2, ...]"
            lines.append(f"# {name} = {value or placeholder}")
        else:
            lines.append(f"# {name} = {_example(key, row['default'], system)}")
    return "\n".join(line for line in lines if line is not None) + "\n"


def _example(key: str, default: str, system: str) -> str:
    given = EXAMPLES.get(key)
    if isinstance(given, dict):
        return given[system]
    if given is not None:
        return given
    if default in ("true", "false"):
        return "true" if default == "false" else "false"
    if default.startswith("= "):
        return CASES[system]["parachute.diameter"]
    return repr(float(default))
