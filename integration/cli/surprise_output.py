"""How the commands print surprises and hypotheses as text (``--json`` prints the records as they are)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from knowledge.formatting import plain, plural

#: Entries of a predictive shown in a text line.
_SHOWN = 3


def _expected(kind: str, expected: Mapping[str, Any], observed: Any) -> str:
    if kind == "acceleration_change":
        if "p95" in expected:
            return (f"expected {plain(expected['p05'])}..{plain(expected['p95'])} m/s^2 "
                    f"(median {plain(expected['median'])})")
        return f"expected median {plain(expected.get('median'))} m/s^2"
    if kind in ("unknown_area", "unexpected_target"):
        if observed is None or observed not in expected:
            key = "new"
        else:
            key = str(observed)
        shown = [f"{a} {plain(p)}" for a, p in list(expected.items())[:_SHOWN] if a != "new"]
        return f"P({key}) = {plain(expected.get(key, 0.0))}; expected {', '.join(shown) or 'nothing'}"
    key = str(observed).lower()
    return f"P({key}) = {plain(expected.get(key, 0.0))}"


def surprise_lines(record: Mapping[str, Any]) -> list[str]:
    """One text line per surprise and per hypothesis change of one action line (its JSON dict).

    Examples
    --------
    ``cup-7 t=74.50 s: rotation_change, 5.2 bits (P(true) = 0.026) -> H6``
    ``cup-7 t=74.50 s: H6 open: state_change filled -> empty (rotation)``
    """
    where = f"{record['object']} t={record['t_start']:.2f} s"
    out = []
    for s in record.get("surprises", ()):
        observed = s.get("observed")
        seen = ("a place in no known area" if s["kind"] == "unknown_area"
                else str(observed).lower() if isinstance(observed, bool)
                else observed if isinstance(observed, str) else plain(observed))
        link = f" -> {s['hypothesis']}" if s.get("hypothesis") else ""
        out.append(f"{where}: {s['kind']}, {s['score']:.1f} bits (saw {seen}; "
                   f"{_expected(s['kind'], s.get('expected') or {}, observed)}){link}")
    for h in record.get("hypotheses", ()):
        at = f" at revision {h['revision']}" if h.get("revision") is not None else ""
        out.append(f"{where}: {h['id']} {h['status']}{at}: {h['kind']} {h['from']} -> {h['to']} "
                   f"({h.get('property', '')})")
    return out


def print_surprises(records: Iterable[Mapping[str, Any]]) -> None:
    """Print :func:`surprise_lines` of every action, under a heading (nothing when there are none)."""
    lines = [line for r in records for line in surprise_lines(r)]
    if lines:
        print("surprises and hypotheses:")
        for line in lines:
            print(f"  {line}")


def surprise_summary(records: Sequence[Mapping[str, Any]]) -> str:
    """``3 surprises; hypotheses: 2 confirmed, 1 refuted, 0 open`` over action lines (in order)."""
    n = sum(len(r.get("surprises", ())) for r in records)
    last: dict[str, str] = {}  # each hypothesis's latest status
    for r in records:
        for h in r.get("hypotheses", ()):
            last[h["id"]] = h["status"]
    counts = [sum(1 for v in last.values() if v == status)
              for status in ("confirmed", "refuted", "open")]
    return (f"{plural(n, 'surprise')}; hypotheses: {counts[0]} confirmed, {counts[1]} refuted, "
            f"{counts[2]} open")
