"""Text of models and expressions for people (reports, error messages, the docs); never for a checker."""

from __future__ import annotations

from .model import (And, Binary, BoolType, Case, Const, Expr, IntType, Ite, Lookup, Model, Neg, Not, Or,
                    Type, Var)

_PREC = {"->": 1, "<->": 1, "or": 2, "and": 3, "=": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4,
         "+": 5, "-": 5, "*": 6, "/": 6, "mod": 6}  # binding strength: parentheses only where needed


def format_expr(e: Expr, max_items: int = 8) -> str:
    """A readable infix rendering (tables and long cases are elided)."""

    def f(x: Expr, outer: int = 0) -> str:
        if isinstance(x, Const):
            return ("TRUE" if x.value else "FALSE") if isinstance(x.value, bool) else str(x.value)
        if isinstance(x, Var):
            return x.name
        if isinstance(x, Not):
            return "!" + f(x.arg, 9)
        if isinstance(x, Neg):
            return "-" + f(x.arg, 9)
        if isinstance(x, (And, Or)):
            op = "and" if isinstance(x, And) else "or"
            sym = " & " if op == "and" else " | "
            items = [f(a, _PREC[op] + 1) for a in x.args[:max_items]]
            if len(x.args) > max_items:
                items.append(f"...{len(x.args) - max_items} more")
            s = sym.join(items)
            return f"({s})" if outer > _PREC[op] else s
        if isinstance(x, Binary):
            p = _PREC[x.op]
            s = f"{f(x.left, p)} {x.op} {f(x.right, p + 1)}"
            return f"({s})" if outer > p else s
        if isinstance(x, Ite):
            return f"({f(x.cond)} ? {f(x.then)} : {f(x.other)})"
        if isinstance(x, Case):
            items = [f"{f(c)} : {f(v)}" for c, v in x.branches[:max_items]]
            if len(x.branches) > max_items:
                items.append(f"...{len(x.branches) - max_items} more")
            items.append(f"TRUE : {f(x.default)}")
            return "case " + "; ".join(items) + " esac"
        if isinstance(x, Lookup):
            head = ", ".join(str(v) for v in x.table[:max_items])
            more = f", ...{len(x.table) - max_items} more" if len(x.table) > max_items else ""
            return f"[{head}{more}][{f(x.index)}]"
        return repr(x)

    return f(e)


def format_model(model: Model) -> str:
    """The whole model as readable text (not any checker's input language)."""
    lines = [f"model {model.name}"]

    def tname(t: Type) -> str:
        if isinstance(t, BoolType):
            return "boolean"
        if isinstance(t, IntType):
            return f"{t.lo}..{t.hi}"
        return "{" + ", ".join(t.values) + "}"

    for n, t in model.state.items():
        lines.append(f"  state {n} : {tname(t)}")
    for n, t in model.inputs.items():
        lines.append(f"  input {n} : {tname(t)}")
    for n in model.define_order():
        lines.append(f"  define {n} := {format_expr(model.defines[n])}")
    for n, opts in model.init.items():
        lines.append(f"  init({n}) := {{{', '.join(format_expr(o) for o in opts)}}}")
    for n, opts in model.next.items():
        lines.append(f"  next({n}) := {{{', '.join(format_expr(o) for o in opts)}}}")
    for n, e in model.invariants.items():
        lines.append(f"  invariant {n} := {format_expr(e)}")
    return "\n".join(lines)
