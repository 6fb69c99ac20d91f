"""How values appear in messages: numbers plainly, whatever array library made them; counts in their number.

A message names what it got. ``repr`` of a numpy scalar reads
``np.float64(6.32)``, which is noise to a person: :func:`plain` gives ``6.32``.
"""

from __future__ import annotations

from numbers import Integral, Real
from typing import Any

import numpy as np


def plain(value: Any) -> str:
    """``value`` for a message: numbers plainly (``6.32``), strings quoted, sequences as ``[a, b]``.

    Parameters
    ----------
    value : object
        A number (Python or numpy), a string, a sequence or array of those, or anything.

    Returns
    -------
    str
    """
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, Integral):
        return str(int(value))
    if isinstance(value, Real):
        return repr(float(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(plain(v) for v in value) + "]"
    return repr(value)


def plural(n: int, word: str, many: str | None = None) -> str:
    """``n`` and ``word`` in the number ``n`` asks for: ``1 recording``, ``2 recordings``.

    Parameters
    ----------
    n : int
    word : str
        The singular.
    many : str, optional
        The plural when it is not ``word + "s"`` (``"classes"``).
    """
    return f"{n} {word if n == 1 else (many or word + 's')}"
