"""Wall 1 around generated discriminator code: an allow-list over its syntax tree.

Discriminators are small pure functions of a state dict (``decompose/state.py``), so the language
they may use is small too, and everything outside it is refused by construction rather than by a
list of known tricks:

- top level: function definitions and literal constants (and a docstring), nothing else;
- inside functions: assignments, ``if``/``for``/``while``, ``return``, expressions;
- names: the function's own parameters and locals, the module's functions and constants, and a
  few pure builtins. ``np`` is never a value: it only starts one of the dotted NumPy paths of
  ``NUMPY``, so no expression can hold a module object (``np.ma.core.builtins`` is refused);
- attributes on anything else: only the array and dict methods of ``VALUE_ATTRIBUTES``;
- no default arguments, ``*args``/``**kwargs``, decorators, lambdas, f-strings, ``:=``, classes,
  imports, ``try``/``with``/``raise``/``global``, generators or ``async``; bounded size.

A rejection is ``SandboxError('line N: rule')``. The second wall, the OS one, is in ``os_wall.py``.
"""

from __future__ import annotations

import ast

MAX_SOURCE_CHARS = 20_000
MAX_LINES = 400
MAX_EXPONENT = 64
"""A constant exponent above this (``10 ** 10**8``) is refused: it would hang the parent's check."""

NUMPY = frozenset(
    (
        "np.abs np.all np.any np.arccos np.arcsin np.arctan np.arctan2 np.argmax np.argmin np.array "
        "np.asarray np.ceil np.clip np.concatenate np.cos np.count_nonzero np.cross np.cumsum "
        "np.deg2rad np.degrees np.diff np.dot np.e np.einsum np.exp np.floor np.hstack np.hypot "
        "np.inf np.isclose np.isfinite np.isnan np.linalg.det np.linalg.inv np.linalg.norm np.log "
        "np.logical_and np.logical_not np.logical_or np.matmul np.max np.maximum np.mean np.median "
        "np.min np.minimum np.ones np.pi np.prod np.rad2deg np.radians np.round np.sign np.sin "
        "np.sort np.sqrt np.square np.stack np.std np.sum np.tan np.trace np.transpose np.vstack "
        "np.where np.zeros "
    ).split()
)
"""The NumPy the code may call or read: pure functions and constants, as full dotted paths."""

VALUE_ATTRIBUTES = frozenset(
    (
        "T all any argmax argmin astype clip copy dot flatten get item items keys max mean min ndim "
        "prod ravel reshape round shape size std sum tolist values "
    ).split()
)
"""Attributes allowed on values (arrays, numbers, the state dict): data and pure methods only."""

BUILTINS = (
    "abs",
    "all",
    "any",
    "bool",
    "dict",
    "enumerate",
    "float",
    "int",
    "len",
    "list",
    "max",
    "min",
    "range",
    "reversed",
    "round",
    "sorted",
    "sum",
    "tuple",
    "zip",
)
"""The builtins the worker provides; every other builtin name is undefined there."""

STATEMENTS = (
    ast.FunctionDef,
    ast.Assign,
    ast.AugAssign,
    ast.If,
    ast.For,
    ast.While,
    ast.Return,
    ast.Expr,
    ast.Pass,
    ast.Break,
    ast.Continue,
)
EXPRESSIONS = (
    ast.BoolOp,
    ast.BinOp,
    ast.UnaryOp,
    ast.Compare,
    ast.IfExp,
    ast.Call,
    ast.Constant,
    ast.Name,
    ast.Attribute,
    ast.Subscript,
    ast.Slice,
    ast.Tuple,
    ast.List,
    ast.Dict,
    ast.ListComp,
    ast.GeneratorExp,
    ast.comprehension,
    ast.keyword,
    ast.arguments,
    ast.arg,
    ast.Module,
)
CONTEXTS_AND_OPERATORS = (ast.expr_context, ast.boolop, ast.operator, ast.unaryop, ast.cmpop)
RULES = {
    ast.Import: "no imports (np is provided)",
    ast.ImportFrom: "no imports (np is provided)",
    ast.ClassDef: "no classes",
    ast.Lambda: "no lambdas",
    ast.JoinedStr: "no f-strings",
    ast.FormattedValue: "no f-strings",
    ast.NamedExpr: "no ':=' assignments",
    ast.With: "no context managers",
    ast.Try: "no exception handling",
    ast.Raise: "no raise",
    ast.Global: "no global state",
    ast.Nonlocal: "no nonlocal state",
    ast.Delete: "no del",
    ast.Yield: "no generators",
    ast.YieldFrom: "no generators",
    ast.AsyncFunctionDef: "no async code",
    ast.Await: "no async code",
    ast.Starred: "no * unpacking",
    ast.Set: "no sets",
    ast.SetComp: "no set comprehensions",
    ast.DictComp: "no dict comprehensions",
    ast.AnnAssign: "no annotations",
    ast.Assert: "no assert",
}


class SandboxError(ValueError):
    """Generated code was rejected or failed when run."""


def check_source(code: str) -> ast.Module:
    """Parse and check ``code``; raises ``SandboxError('line N: rule')`` on the first violation."""
    lines = code.count("\n") + 1
    if len(code) > MAX_SOURCE_CHARS or lines > MAX_LINES:
        raise SandboxError(f"code too long ({len(code)} chars, {lines} lines; limits {MAX_SOURCE_CHARS} / {MAX_LINES})")
    try:
        tree = ast.parse(code)
    except SyntaxError as e:
        raise SandboxError(f"line {e.lineno}: not valid Python ({e.msg})") from None
    except (RecursionError, MemoryError):
        raise SandboxError("code nested too deeply to parse") from None
    module_names = _check_top_level(tree)
    try:
        for function in (n for n in tree.body if isinstance(n, ast.FunctionDef)):
            _FunctionChecker(module_names | _local_names(function)).check(function)
    except RecursionError:
        raise SandboxError("code nested too deeply to check") from None
    return tree


def function_names(code: str) -> list[str]:
    """The names of the functions ``code`` defines, after checking it."""
    return [n.name for n in check_source(code).body if isinstance(n, ast.FunctionDef)]


def _fail(node: ast.AST, rule: str) -> None:
    raise SandboxError(f"line {getattr(node, 'lineno', '?')}: {rule}")


def _check_top_level(tree: ast.Module) -> set[str]:
    """Functions and literal constants only; returns the names they define."""
    names: set[str] = set()
    for i, node in enumerate(tree.body):
        if (
            isinstance(node, ast.Expr)
            and i == 0
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            continue  # the module docstring
        if type(node) in RULES:
            _fail(node, RULES[type(node)])
        if isinstance(node, ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign) and all(isinstance(t, ast.Name) for t in node.targets):
            try:
                ast.literal_eval(node.value)
            except (ValueError, TypeError, SyntaxError, RecursionError, MemoryError):
                _fail(node, "top-level assignments must be literal constants")
            names.update(t.id for t in node.targets)
        else:
            _fail(node, "only functions and literal constants at top level")
    for name in names:
        if name.startswith("_") or name in BUILTINS or name == "np":
            _fail(tree, f"the name {name!r} cannot be defined")
    return names


def _local_names(function: ast.FunctionDef) -> set[str]:
    """Parameters and every name the function binds (assignment, loop or comprehension targets)."""
    names = {a.arg for a in function.args.posonlyargs + function.args.args}
    for node in ast.walk(function):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
    return names


def _numpy_path(node: ast.Attribute) -> str | None:
    """``np.linalg.norm`` for a chain of attributes over the name ``np``; None for other values."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name) and node.id == "np":
        return ".".join(["np", *reversed(parts)])
    return None


class _FunctionChecker(ast.NodeVisitor):
    def __init__(self, known: set[str]):
        self.known = known

    def check(self, function: ast.FunctionDef) -> None:
        args = function.args
        if function.decorator_list:
            _fail(function, "no decorators")
        if args.defaults or args.kw_defaults:
            _fail(function, "no default arguments (they run when the code is loaded)")
        if args.vararg or args.kwarg or args.kwonlyargs:
            _fail(function, "only plain positional parameters")
        if function.returns or any(a.annotation for a in args.posonlyargs + args.args):
            _fail(function, "no annotations")
        for node in function.body:
            self.visit(node)

    def generic_visit(self, node: ast.AST) -> None:
        if type(node) in RULES:
            _fail(node, RULES[type(node)])
        if isinstance(node, ast.FunctionDef):
            _fail(node, "no nested functions")
        if not isinstance(node, STATEMENTS + EXPRESSIONS + CONTEXTS_AND_OPERATORS):
            _fail(node, f"{type(node).__name__} is not allowed")
        super().generic_visit(node)

    def visit_Name(self, node: ast.Name) -> None:
        if node.id == "np":
            _fail(node, "np may only start one of the allowed NumPy paths (e.g. np.linalg.norm)")
        if node.id.startswith("_"):
            _fail(node, f"name {node.id!r} is not allowed")
        if node.id not in self.known and node.id not in BUILTINS:
            _fail(node, f"name {node.id!r} is not defined here or not allowed")

    def visit_Attribute(self, node: ast.Attribute) -> None:
        path = _numpy_path(node)
        if path is not None:
            if path not in NUMPY or not isinstance(node.ctx, ast.Load):
                _fail(node, f"{path} is not one of the allowed NumPy functions")
            return  # the whole chain is checked; its inner nodes are not values
        if node.attr not in VALUE_ATTRIBUTES:
            _fail(node, f"attribute {node.attr!r} is not allowed")
        if not isinstance(node.ctx, ast.Load):
            _fail(node, "attributes cannot be assigned")
        self.visit(node.value)

    def visit_Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, bytes) or node.value is Ellipsis:
            _fail(node, "only numbers, strings, True, False and None constants")

    def visit_BinOp(self, node: ast.BinOp) -> None:
        exponent = node.right
        if (
            isinstance(node.op, ast.Pow)
            and isinstance(exponent, ast.Constant)
            and isinstance(exponent.value, (int, float))
            and abs(exponent.value) > MAX_EXPONENT
        ):
            _fail(node, "exponent too large")
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        if any(k.arg is None for k in node.keywords):
            _fail(node, "no ** unpacking")
        self.generic_visit(node)
