"""Plain-text tables for the command line."""

from __future__ import annotations

from collections.abc import Sequence


def format_table(header: Sequence[str], rows: Sequence[Sequence[object]], title: str | None = None) -> str:
    """Align columns; numbers right-aligned, text left-aligned.

    Parameters
    ----------
    header : sequence of str
    rows : sequence of sequences, each as long as ``header``
    title : str, optional
        A line above the table.
    """
    cells = [[str(h) for h in header]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]

    def is_num(s: str) -> bool:
        return s.replace(".", "", 1).replace("%", "").replace("-", "", 1).strip().isdigit()

    lines = []
    if title:
        lines.append(title)
    for k, r in enumerate(cells):
        parts = [c.rjust(w) if (k and is_num(c)) else c.ljust(w) for c, w in zip(r, widths)]
        lines.append("  ".join(parts).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def pct(x: float | None) -> str:
    """A rate as ``97.8%`` (``-`` for none)."""
    return "-" if x is None else f"{100 * x:.1f}%"
