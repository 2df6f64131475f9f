"""Functions of a fit's parameters written as text: ``"K_phi / (1 + K_Tdelta)"``.

A problem names the quantities it wants reported beside the parameters
(``IdentificationProblem.quantities``); :func:`parse_expression` turns such text into a CasADi
expression, so that its gradient is exact. Only arithmetic on parameter names is accepted,
never Python: the text comes from problem files and result records.
"""

from __future__ import annotations

import ast
import math

import casadi as ca

from bikeopt.errors import BikeoptInputError

_FUNCTIONS = {"sqrt": ca.sqrt, "exp": ca.exp, "log": ca.log}


def parse_expression(text: str, symbols: dict):
    """A CasADi expression from text in parameter names.

    Parameters
    ----------
    text : str
        e.g. ``"K_phi / (1 + K_Tdelta)"`` or ``"omega_c**2 * (1 + K_Tdelta)"``.
    symbols : dict of str -> casadi.SX
        The names it may use.

    Returns
    -------
    casadi.SX

    Raises
    ------
    BikeoptInputError
        On a name that is not a parameter, or syntax beyond arithmetic and ``sqrt``, ``exp``,
        ``log``, ``pi``.
    """
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        raise BikeoptInputError("quantity", text, "an arithmetic expression in parameter "
                                "names (+ - * / **, sqrt, exp, log, pi)") from None
    ops = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
           ast.Pow: lambda a, b: a ** b}

    def walk(node):
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.BinOp) and type(node.op) in ops:
            return ops[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = walk(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id == "pi":
                return math.pi
            if node.id not in symbols:
                raise BikeoptInputError("quantity", text, f"names among {sorted(symbols)} "
                                        f"(not {node.id!r})")
            return symbols[node.id]
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCTIONS and len(node.args) == 1 and not node.keywords):
            return _FUNCTIONS[node.func.id](walk(node.args[0]))
        raise BikeoptInputError("quantity", text, "an arithmetic expression in parameter "
                                "names (+ - * / **, sqrt, exp, log, pi)")

    return walk(tree)


def symbols_of(names) -> dict:
    """One CasADi symbol per parameter name.

    Parameters
    ----------
    names : iterable of str

    Returns
    -------
    dict of str -> casadi.SX
    """
    return {n: ca.SX.sym(n) for n in names}
