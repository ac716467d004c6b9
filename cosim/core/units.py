"""Units of derived quantities, written as the FMUs write theirs (``N.m``, ``kg.m2/s``).

A unit is read into its factors' exponents (``"m/s2"`` is ``{m: 1, s: -2}``), multiplied, and
written back: the factors with a positive exponent joined by ``.``, then ``/`` and those with
a negative one (in parentheses when there are several), each with its exponent unless 1,
``1`` for none. A *unit expression* may name a signal in brackets, ``[u]2.s``, which stands
for that signal's unit: this is how a metric's unit follows the loop's signals
(:data:`cosim.core.metrics.METRICS`).
"""
import re

_FACTOR = re.compile(r"(\[\w+\]|[^\d\[\]\-./()]+)(-?\d+)?")


class UnitError(ValueError):
    """A unit or unit expression that cannot be read; the message names it."""


def factors(text, signals=None):
    """``{factor: exponent}`` of a unit or unit expression.

    Parameters
    ----------
    text : str
        ``"N.m"``, ``"m/s2"``, ``"1"``, ``"(kg.m2)/s"`` or, with ``signals``, ``"[u]2.s"``.
    signals : dict, optional
        ``{signal: unit}`` that a bracketed name ``[signal]`` stands for.

    Raises
    ------
    UnitError
        A part that is not a factor, or a signal not in ``signals``.
    """
    num, slash, den = text.partition("/")
    if "/" in den:
        raise UnitError(f"unit {text!r}: more than one '/'")
    out = {}
    for sign, part in ((1, num), (-1, den)):
        part = part.strip()
        if part.startswith("(") and part.endswith(")"):
            part = part[1:-1]
        for piece in filter(None, part.split(".")):
            if piece == "1":
                continue
            m = _FACTOR.fullmatch(piece)
            if m is None:
                raise UnitError(f"unit {text!r}: cannot read {piece!r}")
            name, power = m.group(1), sign * int(m.group(2) or 1)
            if name.startswith("["):
                signal = name[1:-1]
                if signal not in (signals or {}):
                    raise UnitError(f"unit {text!r}: no unit is known for signal {signal!r}")
                inner = factors(signals[signal])
            else:
                inner = {name: 1}
            for key, e in inner.items():
                out[key] = out.get(key, 0) + power * e
    return {key: e for key, e in out.items() if e}


def written(powers):
    """The unit text of ``{factor: exponent}`` (the order of the keys is kept)."""
    def join(items):
        return ".".join(f"{k}{e if e != 1 else ''}" for k, e in items)
    up = [(k, e) for k, e in powers.items() if e > 0]
    down = [(k, -e) for k, e in powers.items() if e < 0]
    text = join(up) or "1"
    if down:
        text += "/" + (f"({join(down)})" if len(down) > 1 else join(down))
    return text


def resolve(expression, signals):
    """The unit of a unit expression with ``signals`` (``{signal: unit}``): ``"[u]2.s"``
    with ``u`` in ``N.m`` is ``"N2.m2.s"``; :class:`UnitError` if one is unknown."""
    return written(factors(expression, signals))
