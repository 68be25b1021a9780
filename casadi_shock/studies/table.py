"""The results of a batch: one row per case (:class:`Table`), and what a Monte Carlo study says
of them (:class:`MonteCarlo`)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from casadi_shock.problem.units import seconds
from casadi_shock.studies.distributions import Distribution

#: Percentiles summarised by a Monte Carlo study.
PERCENTILES = (50.0, 90.0, 99.0, 99.9)


@dataclass(frozen=True)
class Table:
    """One row per case: the varied inputs, the results and the status, as NumPy columns.

    ``solved_by`` says which solver found a case ("Newton", the batch's fast path; "IPOPT",
    where the fast path did not verify it; "IPOPT (single)", a batch too small to build the fast
    path for; "IPOPT (reefed)", a reefed opening) and ``verified_by`` which integrator decided its
    verification ("DOP853" or "CVODES"); both are empty for a case with no results.
    """

    inputs: dict[str, np.ndarray]
    results: dict[str, np.ndarray]
    status: np.ndarray
    reason: np.ndarray
    solved_by: np.ndarray
    verified_by: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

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

    def write_csv(self, path: str | Path) -> None:
        columns = self.columns()
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(columns)
            for values in zip(*columns.values()):
                writer.writerow(
                    [repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in values]
                )

    def to_pandas(self):
        """The table as a pandas DataFrame (pandas must be installed)."""
        try:
            import pandas
        except ImportError:
            raise ImportError("to_pandas needs pandas: pip install pandas") from None
        return pandas.DataFrame(self.columns())

    def ok(self) -> np.ndarray:
        return self.status == "ok"

    def describe(self) -> str:
        """The table as text: the varied inputs, t_f, F_max and its time, or why not, per case."""
        keys = list(self.inputs)
        lines = [
            "  ".join(f"{k:>20s}" for k in keys)
            + f" {'t_f [s]':>10s} {'F_max':>12s} {'t(F_max)':>9s}  status"
        ]
        for row in self.rows():
            values = "  ".join(f"{row[k]:20.6g}" for k in keys)
            if row["status"] == "ok":
                results = (
                    f"{seconds(row['filling_time'], 10)} {row['max_force']:12.6g}"
                    f" {seconds(row['time_of_max_force'], 9)}"
                )
                lines.append(f"{values} {results}  ok")
            else:
                lines.append(f"{values} {'':10s} {'':12s} {'':9s}  {row['status']}: {row['reason']}")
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

    def describe(self) -> str:
        """The summary as text, with the reasons of the first failed cases."""
        summary = self.summary()
        lines = [f"{summary['solved']} of {summary['samples']} cases solved (seed {self.seed})"]
        for result in ("max_force", "filling_time"):
            entry = summary[result]
            if "mean" not in entry:
                lines.append(f"{result}: no case solved")
            else:
                spread = f", standard deviation {entry['std']:.4g}" if "std" in entry else ""
                lines.append(f"{result}: mean {entry['mean']:.6g}{spread}")
            for name, value in entry.items():
                if name.startswith("p"):
                    low, high = (
                        "none (too few samples)" if v is None else f"{v:.6g}" for v in value["interval"]
                    )
                    lines.append(f"  {name:>6s} {value['value']:12.6g}   95% interval [{low}, {high}]")
            if "linearised" in entry:
                lin = entry["linearised"]
                estimate = f"mean {lin['mean']:.6g}, sd {lin['std']:.4g}"
                lines.append(f"  first-order estimate from the sensitivities: {estimate}")
        failed = self.table.status != "ok"
        for status, reason in zip(self.table.status[failed][:5], self.table.reason[failed][:5]):
            lines.append(f"  failed case: {status}: {reason}")
        return "\n".join(lines)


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
