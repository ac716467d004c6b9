"""The units an FMU variable may carry, read into their SI base exponents.

Runs inside the FMUs (the bindings declare the UnitDefinitions the variables use) and in the
designer, which keeps a unit the FMUs cannot declare out of them. Standard library only.
"""
import re

#: The units a unit may be composed of, with their SI base exponents (UnitDefinitions of
#: FMI 2.0 and 3.0): products with ".", quotients with "/", integer powers written after
#: the name ("m2", "s-1"), parentheses, and "1" (dimensionless): "N.m.s/rad", "1/(kg.m2)".
UNITS = {
    "kg": {"kg": 1},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
}
_UNIT_TOKEN = re.compile(r"\s*(?:([A-Za-z]+)([+-]?[0-9]+)?|(1)(?![0-9])|([./()]))")


def base_units(unit):
    """``{base: exponent}`` of ``unit`` (composed of :data:`UNITS`), zeros left out, the
    bases in the order they first appear; ``ValueError`` naming the part not understood."""
    return _exponents(unit, expand=True)


def unit_factors(unit):
    """``{unit: exponent}`` of ``unit`` as written, each of :data:`UNITS` kept (``N.m/s2``:
    N 1, m 1, s -2), zeros left out; ``ValueError`` as :func:`base_units`."""
    return _exponents(unit, expand=False)


def unit_text(factors):
    """The unit of ``{unit: exponent}`` written as the FMUs write theirs: the positive
    powers joined by ".", then "/" and the negative ones (in parentheses when several),
    each power after its unit unless 1, "1" for none (``{N: 2, s: -3}``: ``N2/s3``)."""
    def join(items):
        return ".".join(f"{u}{e if e != 1 else ''}" for u, e in items)
    up = [(u, e) for u, e in factors.items() if e > 0]
    down = [(u, -e) for u, e in factors.items() if e < 0]
    text = join(up) or "1"
    if down:
        text += "/" + (f"({join(down)})" if len(down) > 1 else join(down))
    return text


def unit_product(*powers):
    """The unit of a product of ``(unit, power)`` pairs, written by :func:`unit_text`:
    ``unit_product(("N.m", 2), ("s", 1))`` is ``N2.m2.s``."""
    total = {}
    for unit, power in powers:
        total = _unit_sum(total, {u: e * power for u, e in unit_factors(unit).items()})
    return unit_text({u: e for u, e in total.items() if e})


def _exponents(unit, expand):
    tokens, pos = [], 0
    while pos < len(unit):
        match = _UNIT_TOKEN.match(unit, pos)
        if not match or match.end() == pos:
            raise ValueError(f"unit {unit!r}: cannot read {unit[pos:]!r}")
        name, power, one, op = match.groups()
        if name is not None and name not in UNITS:
            raise ValueError(f"unit {unit!r}: {name!r} is not one of {', '.join(UNITS)}")
        tokens.append((name, int(power or 1)) if name else (one or op))
        pos = match.end()
    exponents, rest = _unit_quotient(tokens, unit, expand)
    if rest:
        raise ValueError(f"unit {unit!r}: unexpected {_unit_text(rest[0])!r}")
    return {b: e for b, e in exponents.items() if e}


def _unit_quotient(tokens, unit, expand):
    """``(exponents, remaining tokens)`` of a product, divided by the products after '/'
    (``expand``: in SI base units, else in the units as written)."""
    total, tokens = _unit_product(tokens, unit, expand)
    while tokens and tokens[0] == "/":
        divisor, tokens = _unit_product(tokens[1:], unit, expand)
        total = _unit_sum(total, {b: -e for b, e in divisor.items()})
    return total, tokens


def _unit_text(token):
    return f"{token[0]}{token[1] if token[1] != 1 else ''}" if isinstance(token, tuple) \
        else token


def _unit_sum(a, b):
    """The exponents of a product, the bases in the order they first appear."""
    out = dict(a)
    for base, e in b.items():
        out[base] = out.get(base, 0) + e
    return out


def _unit_product(tokens, unit, expand):
    total = {}
    while True:
        if not tokens:
            raise ValueError(f"unit {unit!r}: a factor is missing at the end")
        head, tokens = tokens[0], tokens[1:]
        if head == "(":
            factor, tokens = _unit_quotient(tokens, unit, expand)
            if not tokens or tokens[0] != ")":
                raise ValueError(f"unit {unit!r}: a parenthesis is not closed")
            tokens = tokens[1:]
        elif head == "1":
            factor = {}
        elif isinstance(head, tuple):
            named = UNITS[head[0]] if expand else {head[0]: 1}
            factor = {b: e * head[1] for b, e in named.items()}
        else:
            raise ValueError(f"unit {unit!r}: unexpected {_unit_text(head)!r}")
        total = _unit_sum(total, factor)
        if not tokens or tokens[0] != ".":
            return total, tokens
        tokens = tokens[1:]
