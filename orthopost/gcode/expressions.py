"""NGC expressions: parameters, ``[ ]`` expressions, operators and functions.

The lexer hands this module a *condensed* line: lower case, spaces and
comments removed, with ``cols[i]`` the 1-based source column of character
``i``.  :func:`parse_value` reads one real value (a number, a parameter
reference, a bracketed expression, a unary function or a signed value) and
returns it compiled to a Python callable ``f(env) -> float``, or a plain
``float`` when it is a literal (the common case, no call needed).

``env`` is any object with ``get(n: int) -> float`` (numbered parameter),
``get_named(name: str) -> float`` and ``exists(name: str) -> bool``; an
evaluation problem raises :class:`ExprError` with the column to report.

Semantics follow RS-274/NGC as LinuxCNC implements it: trigonometric
functions work in degrees; ``EQ``/``NE`` compare within 1e-4 (LinuxCNC's
TOLERANCE_EQUAL); ``MOD`` returns a non-negative remainder (fmod, then
+ |divisor| when negative); ``ROUND`` rounds
half away from zero; ``FIX``/``FUP`` are floor/ceiling; operator precedence
(lowest to highest): ``AND OR XOR`` < relational < ``+ -`` < ``* / MOD`` <
``**``, left-associative.
"""

from __future__ import annotations

import math
import re

__all__ = ["ExprError", "parse_value", "parse_bracketed", "parse_param_ref", "evaluate",
           "TOLERANCE_EQUAL", "FUNCTIONS"]

#: Two values compare equal with EQ/NE within this (LinuxCNC's TOLERANCE_EQUAL).
TOLERANCE_EQUAL = 1e-4

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")


class ExprError(Exception):
    """An expression cannot be parsed or evaluated (GC014 at ``column``)."""

    def __init__(self, message: str, column: int):
        super().__init__(message)
        self.message = message
        self.column = column


def evaluate(value, env) -> float:
    """Value of a parsed value: literals pass through, callables are called."""
    return value if type(value) is float else value(env)


# -- functions ---------------------------------------------------------------

def _deg(f):
    return lambda x: f(math.radians(x))


def _checked(name, f, ok):
    def g(x, col):
        if not ok(x):
            raise ExprError(f"argument of {name.upper()} out of range: {x:g}", col)
        return f(x)
    return g


def _round(x):
    return float(math.floor(x + 0.5)) if x >= 0 else -float(math.floor(-x + 0.5))


#: Unary functions: name -> f(x, column).  ATAN takes two arguments (ATAN[y]/[x]),
#: EXISTS a parameter name; both are handled by the parser.
FUNCTIONS = {
    "abs": lambda x, c: abs(x),
    "acos": _checked("acos", lambda x: math.degrees(math.acos(x)), lambda x: -1.0 <= x <= 1.0),
    "asin": _checked("asin", lambda x: math.degrees(math.asin(x)), lambda x: -1.0 <= x <= 1.0),
    "cos": lambda x, c: math.cos(math.radians(x)),
    "exp": lambda x, c: math.exp(x) if x < 709.0 else _overflow(c),
    "fix": lambda x, c: float(math.floor(x)),
    "fup": lambda x, c: float(math.ceil(x)),
    "ln": _checked("ln", math.log, lambda x: x > 0.0),
    "round": lambda x, c: _round(x),
    "sin": lambda x, c: math.sin(math.radians(x)),
    "sqrt": _checked("sqrt", math.sqrt, lambda x: x >= 0.0),
    "tan": lambda x, c: math.tan(math.radians(x)),
}
_FUNCTION_NAMES = sorted([*FUNCTIONS, "atan", "exists"], key=len, reverse=True)


def _overflow(col):
    raise ExprError("numeric overflow in EXP", col)


# -- binary operators ----------------------------------------------------------

def _div(a, b, col):
    if b == 0.0:
        raise ExprError("division by zero", col)
    return a / b


def _mod(a, b, col):
    if b == 0.0:
        raise ExprError("modulo by zero", col)
    r = math.fmod(a, b)
    return r + abs(b) if r < 0.0 else r


def _pow(a, b, col):
    if a < 0.0 and b != math.floor(b):
        raise ExprError(f"negative base {a:g} raised to a non-integer power {b:g}", col)
    try:
        return float(a ** b)
    except (OverflowError, ZeroDivisionError):
        raise ExprError(f"{a:g} ** {b:g} cannot be computed", col) from None


_B = lambda v: 1.0 if v else 0.0  # noqa: E731

#: operator text -> (precedence, f(a, b, column))
OPERATORS = {
    "**": (6, _pow),
    "*": (5, lambda a, b, c: a * b),
    "/": (5, _div),
    "mod": (5, _mod),
    "+": (4, lambda a, b, c: a + b),
    "-": (4, lambda a, b, c: a - b),
    "eq": (3, lambda a, b, c: _B(abs(a - b) < TOLERANCE_EQUAL)),
    "ne": (3, lambda a, b, c: _B(abs(a - b) >= TOLERANCE_EQUAL)),
    "gt": (3, lambda a, b, c: _B(a > b)),
    "ge": (3, lambda a, b, c: _B(a >= b)),
    "lt": (3, lambda a, b, c: _B(a < b)),
    "le": (3, lambda a, b, c: _B(a <= b)),
    "and": (2, lambda a, b, c: _B(a != 0.0 and b != 0.0)),
    "or": (2, lambda a, b, c: _B(a != 0.0 or b != 0.0)),
    "xor": (2, lambda a, b, c: _B((a != 0.0) != (b != 0.0))),
}
_OPERATOR_NAMES = sorted(OPERATORS, key=len, reverse=True)


def _col(cols, i):
    return cols[i] if i < len(cols) else (cols[-1] + 1 if cols else 1)


def parse_value(s: str, i: int, cols) -> tuple[object, int]:
    """Read one real value at ``s[i]``; returns (float or callable, next index)."""
    if i >= len(s):
        raise ExprError("a value is missing at the end of the line", _col(cols, i))
    c = s[i]
    if c == "[":
        return parse_bracketed(s, i, cols)
    if c == "#":
        return parse_param_ref(s, i, cols)
    if c in "+-" and (i + 1 >= len(s) or not (s[i + 1].isdigit() or s[i + 1] == ".")):
        v, j = parse_value(s, i + 1, cols)
        if c == "+":
            return v, j
        if type(v) is float:
            return -v, j
        return (lambda env: -v(env)), j
    if c.isalpha():
        return _parse_function(s, i, cols)
    m = _NUMBER.match(s, i)
    if not m:
        raise ExprError(f"bad number {s[i:i + 12]!r}", _col(cols, i))
    return float(m.group()), m.end()


def parse_bracketed(s: str, i: int, cols) -> tuple[object, int]:
    """Read ``[ expr ]`` starting at the ``[``."""
    start_col = _col(cols, i)
    i += 1
    operands = []
    ops = []  # (precedence, f, column)
    v, i = parse_value(s, i, cols)
    operands.append(v)
    while True:
        if i >= len(s):
            raise ExprError("unclosed '[' in expression", start_col)
        if s[i] == "]":
            i += 1
            break
        for name in _OPERATOR_NAMES:
            if s.startswith(name, i):
                break
        else:
            raise ExprError(f"unknown operator {s[i:i + 6]!r}", _col(cols, i))
        prec, f = OPERATORS[name]
        col = _col(cols, i)
        while ops and ops[-1][0] >= prec:
            _reduce(operands, ops)
        ops.append((prec, f, col))
        v, i = parse_value(s, i + len(name), cols)
        operands.append(v)
    while ops:
        _reduce(operands, ops)
    return operands[0], i


def _reduce(operands, ops):
    _, f, col = ops.pop()
    b = operands.pop()
    a = operands.pop()
    if type(a) is float and type(b) is float:
        operands.append(f(a, b, col))  # constant folding; errors surface at parse time
        return
    operands.append(lambda env: f(evaluate(a, env), evaluate(b, env), col))


def _parse_function(s, i, cols):
    col = _col(cols, i)
    for name in _FUNCTION_NAMES:
        if s.startswith(name, i):
            break
    else:
        raise ExprError(f"unknown function or word {s[i:i + 8]!r} in expression", col)
    j = i + len(name)
    if j >= len(s) or s[j] != "[":
        raise ExprError(f"{name.upper()} needs its argument in [ ]", col)
    if name == "exists":
        k = s.find("]", j)
        if not s.startswith("[#<", j) or k < 0 or s[k - 1] != ">":
            raise ExprError("EXISTS needs a named parameter: EXISTS[#<name>]", col)
        pname = s[j + 3:k - 1]
        return (lambda env: 1.0 if env.exists(pname) else 0.0), k + 1
    arg, j = parse_bracketed(s, j, cols)
    if name == "atan":
        if not s.startswith("/[", j):
            raise ExprError("ATAN needs two arguments: ATAN[y]/[x]", col)
        arg2, j = parse_bracketed(s, j + 1, cols)
        f2 = lambda y, x: math.degrees(math.atan2(y, x))  # noqa: E731
        if type(arg) is float and type(arg2) is float:
            return f2(arg, arg2), j
        return (lambda env: f2(evaluate(arg, env), evaluate(arg2, env))), j
    f = FUNCTIONS[name]
    if type(arg) is float:
        return f(arg, col), j
    return (lambda env: f(arg(env), col)), j


def parse_param_ref(s: str, i: int, cols):
    """Read ``#n``, ``#<name>`` or ``#[expr]`` at the ``#``: returns (getter, ref, next).

    Here we return (value, next) for use as a value; see :func:`parse_target`
    for the assignment form.
    """
    ref, j = parse_target(s, i, cols)
    kind, key, col = ref
    if kind == "named":
        return (lambda env: env.get_named(key, col)), j
    if type(key) is float:
        n = _param_number(key, col)
        return (lambda env: env.get(n, col)), j
    return (lambda env: env.get(_param_number(key(env), col), col)), j


def parse_target(s: str, i: int, cols):
    """Read a parameter reference at ``#``; returns ((kind, key, column), next).

    ``kind`` is ``"named"`` (key: the lower-case name) or ``"number"`` (key: float
    or callable giving the parameter number).
    """
    col = _col(cols, i)
    i += 1
    if i < len(s) and s[i] == "<":
        k = s.find(">", i)
        if k < 0:
            raise ExprError("named parameter without a closing '>'", col)
        name = s[i + 1:k]
        if not name:
            raise ExprError("empty parameter name", col)
        return ("named", name, col), k + 1
    v, j = parse_value(s, i, cols)
    return ("number", v, col), j


def _param_number(v: float, col: int) -> int:
    n = round(v)
    if abs(v - n) > 1e-4:
        raise ExprError(f"parameter number {v:g} is not an integer", col)
    if not 1 <= n <= 5601:
        raise ExprError(f"parameter number {n} out of range 1..5601", col)
    return int(n)


def param_number(v: float, col: int) -> int:
    """Check a parameter number (integer in 1..5601) or raise :class:`ExprError`."""
    return _param_number(v, col)
