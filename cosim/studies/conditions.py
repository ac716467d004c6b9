"""The condition language of a scenario's ``[claim]`` (:mod:`cosim.studies.claims`): its
tokens, terms and parser. A condition is parsed into data, never evaluated as Python::

    condition  := comparison ("or" comparison)*
    comparison := term OP term                    OP: < <= > >= == !=
    term       := NUMBER | 'text' | "text" | REF | NUMBER "*" term | "abs(" term ")"
    REF        := [SCENARIO ":"] RUN "." METRIC   a metric of a run (cosim.core.metrics.METRICS)
                | [SCENARIO ":"] QUANTITY ["." KEY]   an analysis quantity

The claims check the parsed references against a scenario and evaluate them.
"""
from dataclasses import dataclass
import operator
import re

_NAME = r"[A-Za-z_][\w-]*(?::[A-Za-z_][\w-]*)?(?:\.[A-Za-z_]\w*)*"     # [scenario:]head[.key]
#: A reference's text, ``[scenario:]head[.key]``.
REF = re.compile(_NAME)
_TOKEN = re.compile(r"""\s*(?:
      (?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
    | (?P<string>'[^']*'|"[^"]*")
    | (?P<op><=|>=|==|!=|<|>)
    | (?P<punct>[*()])
    | (?P<name>""" + _NAME + r""")
    )""", re.X)
#: The comparison operators.
OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
       "==": operator.eq, "!=": operator.ne}


@dataclass(frozen=True)
class Ref:
    """``[scenario:]head[.key]``: a run's metric (head = run) or an analysis quantity."""

    scenario: str
    head: str
    key: str
    kind: str = ""                  # "metric" or "analysis" once checked

    def __str__(self):
        return ((f"{self.scenario}:" if self.scenario else "") + self.head
                + (f".{self.key}" if self.key else ""))


@dataclass(frozen=True)
class Const:
    value: object


@dataclass(frozen=True)
class Scale:
    factor: float
    term: object


@dataclass(frozen=True)
class Abs:
    term: object


@dataclass(frozen=True)
class Comparison:
    left: object
    op: str
    right: object
    type: str = "number"            # "number" or "text" once checked


@dataclass(frozen=True)
class Condition:
    """A parsed condition: true if any of its comparisons holds (``or``)."""

    text: str
    alternatives: tuple

    def refs(self):
        out = []
        for c in self.alternatives:
            out += _term_refs(c.left) + _term_refs(c.right)
        return out


def _term_refs(term):
    if isinstance(term, Ref):
        return [term]
    if isinstance(term, (Scale, Abs)):
        return _term_refs(term.term)
    return []


def parse_ref(text):
    """The :class:`Ref` of ``[scenario:]head[.key]`` (not checked)."""
    scen, _, rest = text.rpartition(":")
    head, _, key = rest.partition(".")
    return Ref(scen, head, key)


def _tokenize(text, fail):
    tokens, pos = [], 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            fail(f"cannot read {text[pos:].strip()[:20]!r}")
        kind = m.lastgroup
        tokens.append((kind, m.group(kind)))
        pos = m.end()
    return tokens


class _Parser:
    """A condition's ``tokens`` (:func:`_tokenize`) read left to right into terms and
    comparisons; ``fail(message)`` raises."""

    def __init__(self, tokens, fail):
        self.tokens, self.fail, self.pos = tokens, fail, 0

    def peek(self):
        """The next token, ``(None, None)`` at the end."""
        return self.tokens[self.pos] if self.pos < len(self.tokens) else (None, None)

    def take(self):
        """The next token, consumed; fails at the end."""
        if self.pos >= len(self.tokens):
            self.fail("ends too early (expected TERM OP TERM, e.g. adaptive.settling_time < 10)")
        self.pos += 1
        return self.tokens[self.pos - 1]

    def term(self):
        """A number (times a term), a 'text', abs(term) or a reference RUN.METRIC."""
        kind, value = self.take()
        if kind == "number":
            if self.peek() == ("punct", "*"):
                self.take()
                return Scale(float(value), self.term())
            return Const(float(value))
        if kind == "string":
            return Const(value[1:-1])
        if kind == "name" and value == "abs" and self.peek() == ("punct", "("):
            self.take()
            inner = self.term()
            if self.take() != ("punct", ")"):
                self.fail("abs( without its closing )")
            return Abs(inner)
        if kind == "name" and value not in ("or", "abs"):
            return parse_ref(value)
        self.fail(f"expected a number, a 'text', RUN.METRIC or abs(...), found {value!r}")

    def comparison(self):
        """TERM OP TERM."""
        left = self.term()
        kind, op = self.take()
        if kind != "op":
            self.fail(f"expected one of {' '.join(OPS)} after the first term, found {op!r}")
        return Comparison(left, op, self.term())


def parse_condition(text, fail=None):
    """Parse a condition (not checked against a scenario).

    Parameters
    ----------
    text : str
        The condition, e.g. ``"adaptive.settling_time < 2 * standard.settling_time"``.
    fail : callable, optional
        ``fail(message)`` raises; by default a ValueError naming ``text``.

    Returns
    -------
    Condition
    """
    if fail is None:
        def fail(msg):
            raise ValueError(f"condition {text!r}: {msg}")
    parser = _Parser(_tokenize(text, fail), fail)
    alternatives = [parser.comparison()]
    while parser.peek() == ("name", "or"):
        parser.take()
        alternatives.append(parser.comparison())
    if parser.pos != len(parser.tokens):
        fail(f"unexpected {parser.tokens[parser.pos][1]!r} after a complete comparison (join "
             "comparisons with 'or'; list conditions that must all hold as separate strings)")
    return Condition(text, tuple(alternatives))
