"""What the results' ``plot(ax=None)`` and ``_repr_html_`` share: the Axes to draw on, and a small
HTML table. matplotlib is imported only when something is drawn, ``pyplot`` only where no Axes is
given."""

from __future__ import annotations

import threading
from collections.abc import Iterable

#: pyplot's figures are global state: one thread makes one at a time.
_PYPLOT = threading.Lock()


def axes(ax=None):
    """``ax``, or the Axes of a new pyplot figure where None."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    with _PYPLOT:
        _, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    return ax


def label(name: str, unit: str) -> str:
    """An axis label: ``name [unit]``, or the name alone for a dimensionless number."""
    return name if unit in ("", "1") else f"{name} [{unit}]"


def html_table(title: str, rows: Iterable[tuple[str, str]]) -> str:
    """A two-column HTML table under a title, for a result's ``_repr_html_``."""
    import html

    cells = "".join(
        f"<tr><td style='text-align:left'>{html.escape(name)}</td>"
        f"<td style='text-align:right'>{html.escape(value)}</td></tr>"
        for name, value in rows
    )
    return f"<div><strong>{html.escape(title)}</strong><table>{cells}</table></div>"
