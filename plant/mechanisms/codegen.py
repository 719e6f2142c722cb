"""The compiled step of a mechanism: numba source generated from its CasADi expression graph.

:func:`numba_source` walks the instructions of an ``SX`` function (its algorithm, as CasADi's
own virtual machine runs it) and writes them out as straight-line Python, one assignment per
instruction, which ``numba.njit`` compiles. So the compiled step is the CasADi step itself,
in the same operations and order, not a second writing of the equations. The source goes
into the cache of generated code (:func:`plant._codegen.cached_source`), named by a hash of
the source, and numba caches its machine code next to it: the first use of a mechanism
compiles (a few seconds), later processes load it.

A generated module holds

* ``derivative(s, u, p, out)``: ``ds/dt`` into ``out``;
* ``step(s, u, p, dt, out)``: one integrator step into ``out``;
* ``rollout(S, U, p, dt)``: steps ``S[k] -> S[k+1]`` under ``U[k]`` for every ``k``, stopping
  at a non-finite state (or one beyond :data:`plant.validation.MAGNITUDE_LIMIT`); returns the
  number of steps taken.

The functions use numpy's error model: a division by zero or the square root of a negative
number gives inf or NaN (which ``rollout`` stops at, and the callers report) instead of
raising inside the compiled loop, and no check is paid for on every division.

``s``, ``out``, ``S`` and ``U`` are float arrays; the parameters ``p`` of ``derivative`` and
``step`` are a tuple of floats (``rollout`` takes an array and makes the tuple once), so that
in the loop the compiler keeps the parameters, and every expression of them alone, out of
the per-step work, as it does for the hand-written kernel.
"""
from __future__ import annotations

import importlib.util
import math
import sys

import casadi as ca
import numba

from plant import _codegen
from plant.validation import MAGNITUDE_LIMIT

_BINARY = {
    ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}",
    ca.OP_DIV: "{0} / {1}", ca.OP_POW: "{0} ** {1}", ca.OP_CONSTPOW: "{0} ** {1}",
    ca.OP_ATAN2: "math.atan2({0}, {1})", ca.OP_FMIN: "min({0}, {1})",
    ca.OP_FMAX: "max({0}, {1})", ca.OP_HYPOT: "math.hypot({0}, {1})",
    ca.OP_FMOD: "math.fmod({0}, {1})", ca.OP_COPYSIGN: "math.copysign({0}, {1})",
    ca.OP_LT: "1.0 if {0} < {1} else 0.0", ca.OP_LE: "1.0 if {0} <= {1} else 0.0",
    ca.OP_EQ: "1.0 if {0} == {1} else 0.0", ca.OP_NE: "1.0 if {0} != {1} else 0.0",
    ca.OP_AND: "1.0 if ({0} != 0.0 and {1} != 0.0) else 0.0",
    ca.OP_OR: "1.0 if ({0} != 0.0 or {1} != 0.0) else 0.0",
    ca.OP_IF_ELSE_ZERO: "{1} if {0} != 0.0 else 0.0",
}
_UNARY = {
    ca.OP_ASSIGN: "{0}", ca.OP_NEG: "-{0}", ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "{0} + {0}",
    ca.OP_INV: "1.0 / {0}", ca.OP_SQRT: "math.sqrt({0})", ca.OP_EXP: "math.exp({0})",
    ca.OP_LOG: "math.log({0})", ca.OP_SIN: "math.sin({0})", ca.OP_COS: "math.cos({0})",
    ca.OP_TAN: "math.tan({0})", ca.OP_ASIN: "math.asin({0})", ca.OP_ACOS: "math.acos({0})",
    ca.OP_ATAN: "math.atan({0})", ca.OP_SINH: "math.sinh({0})", ca.OP_COSH: "math.cosh({0})",
    ca.OP_TANH: "math.tanh({0})", ca.OP_FABS: "abs({0})", ca.OP_FLOOR: "math.floor({0})",
    ca.OP_CEIL: "math.ceil({0})", ca.OP_ERF: "math.erf({0})", ca.OP_LOG1P: "math.log1p({0})",
    ca.OP_EXPM1: "math.expm1({0})",
    ca.OP_SIGN: "(1.0 if {0} > 0.0 else (-1.0 if {0} < 0.0 else {0}))",
    ca.OP_NOT: "1.0 if {0} == 0.0 else 0.0",
}

_TEMPLATE = '''"""Generated from the CasADi expression graph of the mechanism {name!r}
(plant.mechanisms.codegen); regenerated whenever that graph changes, never edited."""
import math

import numba


@numba.njit(cache=True, nogil=True, error_model="numpy")
def derivative(s, u, p, out):
{derivative}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def step(s, u, p, dt, out):
{step}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def rollout(S, U, p, dt):
    n = S.shape[1]
    pt = {unpack}
    for k in range(U.shape[0]):
        step(S[k], U[k], pt, dt, S[k + 1])
        for i in range(n):
            if not abs(S[k + 1, i]) <= {limit!r}:
                return k
    return U.shape[0]
'''


def _literal(value: float) -> str:
    if math.isnan(value):
        return "math.nan"
    if math.isinf(value):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(float(value))


def function_body(function, arguments, indent: str = "    ") -> str:
    """The body of a Python function evaluating the ``SX`` function ``function`` in the
    order of CasADi's own algorithm, writing its single (dense) output into ``out``.

    Parameters
    ----------
    function : casadi.Function
        An ``SX`` function with one output.
    arguments : sequence of str
        For each input of ``function``, the Python expression it is read from: an array
        name (its nonzero ``k`` is read as ``name[k]``) or, ending in ``"!"``, a scalar name.
    indent : str
        Prefix of every line.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        For an operation the generator does not know (named in the message).
    """
    if not function.is_a("SXFunction"):
        raise ValueError(f"function must be a casadi SX function, got {function.class_name()}")
    names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    lines = []
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        args = function.instruction_input(k)
        res = function.instruction_output(k)
        if op == ca.OP_INPUT:
            src = arguments[args[0]]
            expr = src[:-1] if src.endswith("!") else f"{src}[{args[1]}]"
            lines.append(f"w{res[0]} = {expr}")
        elif op == ca.OP_OUTPUT:
            lines.append(f"out[{res[1]}] = w{args[0]}")
        elif op == ca.OP_CONST:
            lines.append(f"w{res[0]} = {_literal(function.instruction_constant(k))}")
        elif op in _BINARY:
            lines.append(f"w{res[0]} = " + _BINARY[op].format(f"w{args[0]}", f"w{args[1]}"))
        elif op in _UNARY:
            lines.append(f"w{res[0]} = " + _UNARY[op].format(f"w{args[0]}"))
        else:
            raise ValueError(f"the generated step does not support CasADi's "
                             f"{names.get(op, op)} operation; write the mechanism with "
                             "arithmetic and elementary functions")
    return "\n".join(indent + line for line in lines) or indent + "pass"


def numba_source(name: str, model, step) -> str:
    """The source of the generated module (see the module notes).

    Parameters
    ----------
    name : str
        The mechanism's name (for the module's docstring).
    model : casadi.Function
        ``(s, u, p) -> ds`` (SX, dense output).
    step : casadi.Function
        ``(s, u, p, dt) -> s_next`` (SX, dense output).

    Returns
    -------
    str
    """
    n_p = model.nnz_in(2)
    unpack = "(" + "".join(f"p[{i}], " for i in range(n_p)) + ")" if n_p else "()"
    return _TEMPLATE.format(name=name, limit=MAGNITUDE_LIMIT, unpack=unpack,
                            derivative=function_body(model, ("s", "u!", "p")),
                            step=function_body(step, ("s", "u!", "p", "dt!")))


def load(name: str, model, step):
    """The generated module of ``model`` and ``step``, from the cache (written on a miss).

    Parameters
    ----------
    name : str
        The mechanism's name.
    model, step : casadi.Function
        As :func:`numba_source` takes them.

    Returns
    -------
    module
        With the compiled functions ``derivative``, ``step`` and ``rollout``.
    """
    text = numba_source(name, model, step)
    key = _codegen.problem_key(text, "numba", numba.__version__)
    modname = f"mechanism_{key}"
    if modname in sys.modules:
        return sys.modules[modname]
    path, _ = _codegen.cached_source("mechanism", key, text)
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[modname] = module
    return module
