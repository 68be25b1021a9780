"""The results of a batch: one row per case (:class:`Table`), and what a Monte Carlo study says
of them (:class:`MonteCarlo`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from casadi_shock import plotting
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.catalogue import input_unit
from casadi_shock.problem.units import seconds
from casadi_shock.studies.distributions import Distribution

#: Percentiles summarised by a Monte Carlo study.
PERCENTILES = (50.0, 90.0, 99.0, 99.9)


@dataclass(frozen=True)
class Table:
    """One row per case: the varied inputs, the results and the status, as NumPy columns.

    ``solved_by`` says which solver found a case ("Newton", "IPOPT" or "IPOPT (single)") and
    ``verified_by`` which integrator decided its verification ("DOP853" or "CVODES"), both empty
    for a case with no results; ``units`` is the problem's unit system (:meth:`unit`).
    """

    inputs: dict[str, np.ndarray]
    results: dict[str, np.ndarray]
    status: np.ndarray
    reason: np.ndarray
    solved_by: np.ndarray
    verified_by: np.ndarray
    units: str = "imperial"

    def __len__(self) -> int:
        return len(self.status)

    def unit(self, column: str) -> str:
        """The unit of a column: an input's, a result's, or "" for the text columns."""
        if column in self.inputs:
            return input_unit(column, self.units)
        if column in self.results:
            return unit_systems.result_unit(column, self.units)
        return ""

    def units_of_columns(self) -> dict[str, str]:
        """The unit of every column of numbers, by name."""
        return {name: self.unit(name) for name in (*self.inputs, *self.results)}

    def columns(self) -> dict[str, np.ndarray]:
        return {
            **self.inputs,
            **self.results,
            "status": self.status,
            "reason": self.reason,
            "solved_by": self.solved_by,
            "verified_by": self.verified_by,
        }

    def rows(self) -> list[dict]:
        """One JSON-ready dict per case (NaN results of failed cases as None)."""
        names = list(self.columns())
        out = []
        for values in zip(*self.columns().values()):
            row = {}
            for name, value in zip(names, values):
                if isinstance(value, (float, np.floating)):
                    row[name] = float(value) if math.isfinite(value) else None
                else:
                    row[name] = str(value)
            out.append(row)
        return out

    def to_dict(self) -> dict:
        """The table as JSON-ready values: ``cases``, one dict per case (:meth:`rows`), the unit
        system and ``units``, the unit of every column of numbers."""
        return {"cases": self.rows(), "unit_system": self.units, "units": self.units_of_columns()}

    def write_csv(self, path: str | Path) -> None:
        """Write the table, one row per case, each column's unit in the header."""
        unit_systems.write_table(path, self.columns(), self.units_of_columns())

    def to_pandas(self):
        """The table as a pandas DataFrame, the units in ``frame.attrs["units"]``."""
        return unit_systems.to_frame(self.columns(), self.units_of_columns())

    def __repr__(self) -> str:
        solved = int(self.ok().sum())
        inputs = ", ".join(f"{key} [{self.unit(key)}]" for key in self.inputs)
        return f"<Table: {len(self)} cases, {solved} solved; varied {inputs}>"

    def _repr_html_(self) -> str:
        rows = [("cases", f"{len(self)} ({int(self.ok().sum())} solved)")]
        for key, column in self.inputs.items():
            rows.append((key, f"{column.min():.6g} to {column.max():.6g} {self.unit(key)}"))
        for result in ("filling_time", "max_force"):
            found = self.results[result][self.ok()]
            if found.size:
                rows.append((result, f"{found.min():.6g} to {found.max():.6g} {self.unit(result)}"))
        return plotting.html_table("Table", rows)

    def plot(self, result: str = "max_force", ax=None, **style):
        """A result over the first varied input, one line per value of the others (the failed
        cases left out), on ``ax`` (a new figure's where None); ``style`` goes to the lines
        (``label`` and ``color`` to a table of one line). Returns the Axes."""
        keys = list(self.inputs)
        first, rest = self.inputs[keys[0]], [self.inputs[k] for k in keys[1:]]
        others = [tuple(row) for row in zip(*rest)] if rest else [()] * len(first)
        ax = plotting.axes(ax)
        ok = self.ok()
        for index, group in enumerate(dict.fromkeys(others)):
            chosen = np.array([o == group for o in others]) & ok
            label = ", ".join(f"{k} = {v:g} {self.unit(k)}" for k, v in zip(keys[1:], group)) or None
            line = {"color": f"C{index}", "label": label, "marker": "o", **style}
            ax.plot(first[chosen], self.results[result][chosen], **line)
        ax.set_xlabel(plotting.label(keys[0], self.unit(keys[0])))
        ax.set_ylabel(plotting.label(result, self.unit(result)))
        if len(keys) > 1 or "label" in style:
            ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
        return ax

    def ok(self) -> np.ndarray:
        return self.status == "ok"

    def describe(self) -> str:
        """The table as text: the varied inputs, t_f, F_max and its time, or why not, per case."""
        keys = list(self.inputs)
        force = f"F_max [{self.unit('max_force')}]"
        lines = [
            "  ".join(f"{unit_systems.header(k, self.unit(k)):>20s}" for k in keys)
            + f" {'t_f [s]':>10s} {force:>12s} {'t(F_max) [s]':>12s}  status"
        ]
        for row in self.rows():
            values = "  ".join(f"{row[k]:20.6g}" for k in keys)
            if row["status"] == "ok":
                results = (
                    f"{seconds(row['filling_time'], 10)} {row['max_force']:12.6g}"
                    f" {seconds(row['time_of_max_force'], 12)}"
                )
                lines.append(f"{values} {results}  ok")
            else:
                lines.append(f"{values} {'':10s} {'':12s} {'':12s}  {row['status']}: {row['reason']}")
        return "\n".join(lines)


@dataclass(frozen=True)
class MonteCarlo:
    """A Monte Carlo study: the table and what it says of F_max and t_f."""

    table: Table
    distributions: dict[str, Distribution]
    seed: int
    linearised: dict[str, dict[str, float]] | None = field(default=None)

    def summary(self, confidence: float = 0.95) -> dict:
        """Mean, standard deviation and percentiles (with distribution-free confidence intervals
        from the binomial distribution of order statistics) of F_max and t_f over the solved
        cases; beside them the first-order estimate from the sensitivities at the inputs' means.
        With no solved case there are none of these; with one, no standard deviation."""
        out = {"samples": len(self.table), "solved": int(self.table.ok().sum())}
        for result in ("max_force", "filling_time"):
            values = np.sort(self.table.results[result][self.table.ok()])
            n = len(values)
            entry = {"mean": float(values.mean())} if n else {}
            if n > 1:
                entry["std"] = float(values.std(ddof=1))
            for q in PERCENTILES if n else ():
                low, high = order_statistic_ranks(n, q / 100, confidence)
                entry[f"p{q:g}"] = {
                    "value": float(np.percentile(values, q)),
                    "interval": [
                        None if low is None else float(values[low - 1]),
                        None if high is None else float(values[high - 1]),
                    ],
                }
            if self.linearised:
                entry["linearised"] = self.linearised[result]
            out[result] = entry
        return out

    def to_dict(self) -> dict:
        """The study as JSON-ready values: :meth:`summary`, the distributions, the seed, and
        ``units`` for the summary's results and the table's columns."""
        summary = self.summary()
        for result in ("max_force", "filling_time"):  # each statistic in its result's unit
            summary[result]["unit"] = self.table.unit(result)
        return {
            "summary": summary,
            "distributions": {key: str(d) for key, d in self.distributions.items()},
            "seed": self.seed,
            **self.table.to_dict(),
            "units": {**self.table.units_of_columns(), "samples": "1", "solved": "1", "seed": "1"},
        }

    def describe(self) -> str:
        """The summary as text, with the reasons of the first failed cases."""
        summary = self.summary()
        lines = [f"{summary['solved']} of {summary['samples']} cases solved (seed {self.seed})"]
        for result in ("max_force", "filling_time"):
            entry, unit = summary[result], self.table.unit(result)
            if "mean" not in entry:
                lines.append(f"{result}: no case solved")
            else:
                spread = f", standard deviation {entry['std']:.4g} {unit}" if "std" in entry else ""
                lines.append(f"{result} [{unit}]: mean {entry['mean']:.6g} {unit}{spread}")
            for name, value in entry.items():
                if name.startswith("p"):
                    low, high = (
                        "none (too few samples)" if v is None else f"{v:.6g}" for v in value["interval"]
                    )
                    lines.append(
                        f"  {name:>6s} {value['value']:12.6g} {unit}   95% interval [{low}, {high}] {unit}"
                    )
            if "linearised" in entry:
                lin = entry["linearised"]
                estimate = f"mean {lin['mean']:.6g} {unit}, sd {lin['std']:.4g} {unit}"
                lines.append(f"  first-order estimate from the sensitivities: {estimate}")
        failed = self.table.status != "ok"
        for status, reason in zip(self.table.status[failed][:5], self.table.reason[failed][:5]):
            lines.append(f"  failed case: {status}: {reason}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<MonteCarlo: {len(self.table)} cases, {int(self.table.ok().sum())} solved, seed {self.seed}>"

    def _repr_html_(self) -> str:
        summary = self.summary()
        rows = [("cases", f"{summary['samples']} ({summary['solved']} solved), seed {self.seed}")]
        for result in ("max_force", "filling_time"):
            entry, unit = summary[result], self.table.unit(result)
            if "mean" in entry:
                rows.append((f"{result}: mean", f"{entry['mean']:.6g} {unit}"))
                if "std" in entry:
                    rows.append((f"{result}: standard deviation", f"{entry['std']:.4g} {unit}"))
                rows.append((f"{result}: 99th percentile", f"{entry['p99']['value']:.6g} {unit}"))
        return plotting.html_table("MonteCarlo", rows)

    def plot(self, result: str = "max_force", ax=None):
        """The histogram of a result over the solved cases, on ``ax`` (a new figure's where
        None); returns the Axes."""
        values = self.table.results[result][self.table.ok()]
        ax = plotting.axes(ax)
        ax.hist(values, bins=min(60, max(10, len(values) // 20)), color="C0")
        ax.set_xlabel(plotting.label(result, self.table.unit(result)))
        ax.set_ylabel("cases")
        ax.set_title(f"Monte Carlo, {len(values)} solved cases, seed {self.seed}")
        return ax


def order_statistic_ranks(n: int, share: float, confidence: float) -> tuple[int | None, int | None]:
    """The ranks (from 1) of the order statistics that bracket the ``share`` quantile of n
    samples with at least ``confidence``, whatever the distribution: the count of samples below
    the quantile is binomial (n, share), so X_(l) lies below it with probability P(B >= l) and
    X_(u) above it with P(B <= u - 1). Each side takes half of 1 - confidence; a side that no
    rank reaches with so few samples is None (no bound)."""
    from scipy.stats import binom  # not at import: only a Monte Carlo summary needs it

    tail = (1 - confidence) / 2
    cdf = binom.cdf(np.arange(n), n, share)  # P(B <= j), j = rank - 1
    lows = np.flatnonzero(cdf <= tail)
    highs = np.flatnonzero(cdf >= 1 - tail)
    return (
        int(lows[-1]) + 1 if lows.size else None,
        int(highs[0]) + 1 if highs.size else None,
    )
