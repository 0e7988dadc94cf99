"""RS274/NGC expressions (LinuxCNC 2.9): the tree of a value, and its evaluation.

A value is a ``float`` (a constant) or a tuple node, built by :mod:`tiarapost.gcode.syntax`
from the grammar's ``value`` / ``expr`` rules::

    ("#", node, col)              numbered parameter #n (n = the node's value, an integer)
    ("<", name, col)              named parameter #<name> (name lower-case, blanks removed;
                                  a leading "_" = global)
    ("neg", node)                 unary minus (binds tighter than any operator)
    ("f", NAME, node, col)        unary function: ABS ACOS ASIN COS EXP FIX FUP ROUND LN SIN SQRT TAN
    ("atan", y, x, col)           ATAN[y]/[x] = atan2(y, x) in degrees
    ("exists", name)              EXISTS[#<name>]: 1.0 if the named parameter is defined
    ("op", OP, left, right, col)  binary operator

Semantics follow LinuxCNC's ``interp_read.cc`` / ``interp_execute.cc`` (checked against
``rs274``): every level is left-associative (``2**3**2`` = 64); angles are degrees; the
comparisons EQ NE GT GE LT LE and the logic AND OR XOR give 1.0 or 0.0, with
:data:`TOLERANCE_EQUAL` for EQ and NE; ``a MOD b`` is ``fmod`` made non-negative; ROUND rounds
half away from zero; a calculation that is not finite is an error.
"""
from __future__ import annotations

import math

TOLERANCE_EQUAL = 0.0001
"""EQ and NE treat numbers closer than this as equal (LinuxCNC's TOLERANCE_EQUAL); GT GE LT
LE compare exactly (as rs274 does)."""


class EvalError(Exception):
    """An expression or parameter that cannot be evaluated: 1-based ``column``, ``message``."""

    def __init__(self, column: int, message: str):
        super().__init__(message)
        self.column = column
        self.message = message


_DEG = math.pi / 180.0


def _asin(x, col):
    if not -1.0 <= x <= 1.0:
        raise EvalError(col, "argument to asin out of range (must be within [-1, 1])")
    return math.asin(x) / _DEG


def _acos(x, col):
    if not -1.0 <= x <= 1.0:
        raise EvalError(col, "argument to acos out of range (must be within [-1, 1])")
    return math.acos(x) / _DEG


def _ln(x, col):
    if x <= 0.0:
        raise EvalError(col, "zero or negative argument to ln")
    return math.log(x)


def _sqrt(x, col):
    if x < 0.0:
        raise EvalError(col, "negative argument to sqrt")
    return math.sqrt(x)


def _exp(x, col):
    try:
        return math.exp(x)
    except OverflowError:
        raise EvalError(col, "calculation resulted in infinity (EXP overflows)") from None


def _round(x, col):
    return float(math.floor(x + 0.5)) if x >= 0.0 else -float(math.floor(-x + 0.5))


FUNCTIONS = {
    "ABS": lambda x, c: abs(x),
    "ACOS": _acos,
    "ASIN": _asin,
    "COS": lambda x, c: math.cos(x * _DEG),
    "EXP": _exp,
    "FIX": lambda x, c: float(math.floor(x)),
    "FUP": lambda x, c: float(math.ceil(x)),
    "ROUND": _round,
    "LN": _ln,
    "SIN": lambda x, c: math.sin(x * _DEG),
    "SQRT": _sqrt,
    "TAN": lambda x, c: math.tan(x * _DEG),
}
"""The unary functions by upper-case name; each takes (argument, column)."""


def _div(a, b, col):
    if b == 0.0:
        raise EvalError(col, "attempt to divide by zero")
    return a / b


def _mod(a, b, col):
    if b == 0.0:
        raise EvalError(col, "attempt to divide by zero (MOD 0)")
    r = math.fmod(a, b)
    return r + abs(b) if r < 0.0 else r


def _pow(a, b, col):
    if a < 0.0 and b != math.floor(b):
        raise EvalError(col, "attempt to raise negative to non-integer power")
    if a == 0.0 and b < 0.0:
        raise EvalError(col, "attempt to divide by zero (0 raised to a negative power)")
    try:
        return math.pow(a, b)
    except OverflowError:
        raise EvalError(col, "calculation resulted in infinity (** overflows)") from None


OPERATORS = {
    "**": _pow,
    "*": lambda a, b, c: a * b,
    "/": _div,
    "MOD": _mod,
    "+": lambda a, b, c: a + b,
    "-": lambda a, b, c: a - b,
    "EQ": lambda a, b, c: 1.0 if abs(a - b) < TOLERANCE_EQUAL else 0.0,
    "NE": lambda a, b, c: 0.0 if abs(a - b) < TOLERANCE_EQUAL else 1.0,
    "GT": lambda a, b, c: 1.0 if a > b else 0.0,
    "GE": lambda a, b, c: 1.0 if a >= b else 0.0,
    "LT": lambda a, b, c: 1.0 if a < b else 0.0,
    "LE": lambda a, b, c: 1.0 if a <= b else 0.0,
    "AND": lambda a, b, c: 0.0 if a == 0.0 or b == 0.0 else 1.0,
    "OR": lambda a, b, c: 0.0 if a == 0.0 and b == 0.0 else 1.0,
    "XOR": lambda a, b, c: 1.0 if (a == 0.0) != (b == 0.0) else 0.0,
}
"""The binary operators by upper-case spelling; each takes (left, right, column)."""


def evaluate(node, scope) -> float:
    """The value of ``node``; parameters are read through ``scope`` (see :class:`Scope`).

    Raises :class:`EvalError` (with the column of the operator, function or parameter)."""
    if node.__class__ is float:
        return node
    kind = node[0]
    if kind == "#":
        return scope.numbered(parameter_number(evaluate(node[1], scope), node[2]), node[2])
    if kind == "<":
        return scope.named(node[1], node[2])
    if kind == "op":
        a = evaluate(node[2], scope)
        b = evaluate(node[3], scope)
        v = OPERATORS[node[1]](a, b, node[4])
        if v != v or v in (math.inf, -math.inf):
            raise EvalError(node[4], f"calculation resulted in {'not a number' if v != v else 'infinity'} "
                                     f"({node[1]})")
        return v
    if kind == "neg":
        return 0.0 - evaluate(node[1], scope)
    if kind == "f":
        v = FUNCTIONS[node[1]](evaluate(node[2], scope), node[3])
        if v != v or v in (math.inf, -math.inf):
            raise EvalError(node[3], f"calculation resulted in infinity ({node[1]})")
        return v
    if kind == "atan":
        return math.atan2(evaluate(node[1], scope), evaluate(node[2], scope)) / _DEG
    if kind == "exists":
        return 1.0 if scope.exists(node[1]) else 0.0
    raise AssertionError(node)  # pragma: no cover - syntax builds no other node


def parameter_number(value: float, col: int) -> int:
    """``value`` as a parameter number (an integer within LinuxCNC's close-to-integer
    tolerance); range checking is the table's (``params.check_number``)."""
    n = round(value)
    if abs(value - n) > TOLERANCE_INTEGER:
        raise EvalError(col, f"non-integer value for a parameter number: #{value:g}")
    return int(n)


TOLERANCE_INTEGER = 0.0001
"""A value this close to an integer counts as that integer (parameter and o-word numbers)."""


class Scope:
    """What :func:`evaluate` needs to read parameters (implemented by the NGC executor)."""

    def numbered(self, n: int, col: int) -> float:  # pragma: no cover - protocol
        raise NotImplementedError

    def named(self, name: str, col: int) -> float:  # pragma: no cover - protocol
        raise NotImplementedError

    def exists(self, name: str) -> bool:  # pragma: no cover - protocol
        raise NotImplementedError
