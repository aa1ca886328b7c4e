"""The tape of elementary operations a cse'd SymPy program is lowered to, and its derivatives:
forward-mode tangents (the Jacobian) and a reverse sweep (the gradient ``J^T lam``, whose
tangents give the Hessian)."""
from __future__ import annotations

import numpy as np

from ocframe.core.errors import OcframeError

# After sympy.cse the program is lowered to a tape of elementary operations on named operands (a
# name, or a float constant).  Derivatives are built on the tape in plain Python: SymPy's own diff
# and its constructors are what made the first version spend seconds per family.
#   ("add", ((coef, operand), ...), const)   sum of coef*operand + const
#   ("mul", coef, (operand, ...))            coef * product
#   ("pow", operand, exponent)               operand ** exponent (exponent a float)
#   ("fn", name, operand)                    numpy function of one operand

_FN = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sinh": "sinh",
       "cosh": "cosh", "tanh": "tanh", "asin": "arcsin", "acos": "arccos", "atan": "arctan",
       "Abs": "abs", "sign": "sign"}


class Tape:
    def __init__(self):
        self.nodes: dict[str, tuple] = {}
        self.order: list[str] = []
        self.memo: dict[tuple, str] = {}  # hash-consing: equal nodes share one name
        self.tan: dict[str, dict] = {}    # forward tangents: operand -> {input index: operand}

    # -- construction, with the algebra that keeps the tape small
    def _emit(self, node):
        name = self.memo.get(node)
        if name is None:
            name = f"t{len(self.order)}"
            self.nodes[name] = node
            self.order.append(name)
            self.memo[node] = name
        return name

    def add(self, terms, const=0.0):
        acc: dict = {}
        for c, a in terms:
            if isinstance(a, float):
                const += c * a
            elif c != 0:
                acc[a] = acc.get(a, 0.0) + c
        items = tuple(sorted((a, c) for a, c in acc.items() if c != 0))
        if not items:
            return float(const)
        if len(items) == 1 and items[0][1] == 1.0 and const == 0:
            return items[0][0]
        return self._emit(("add", tuple((c, a) for a, c in items), float(const)))

    def mul(self, coef, factors):
        ops = []
        for a in factors:
            if isinstance(a, float):
                coef *= a
            else:
                ops.append(a)
        if coef == 0:
            return 0.0
        if not ops:
            return float(coef)
        if len(ops) == 1 and coef == 1.0:
            return ops[0]
        if len(ops) == 1:
            return self._emit(("add", ((float(coef), ops[0]),), 0.0))
        return self._emit(("mul", float(coef), tuple(sorted(ops))))

    def pow(self, a, e):
        if isinstance(a, float):
            return a ** e
        if e == 0:
            return 1.0
        if e == 1:
            return a
        return self._emit(("pow", a, float(e)))

    def fn(self, f, a):
        if isinstance(a, float):
            return float(getattr(np, _FN[f])(a))
        return self._emit(("fn", f, a))

    # -- local partial derivatives of a node with respect to each operand
    def partials(self, name):
        node = self.nodes[name]
        kind = node[0]
        if kind == "add":
            return [(a, c) for c, a in node[1]]
        if kind == "mul":
            coef, ops = node[1], node[2]
            out = []
            for i, a in enumerate(ops):
                out.append((a, self.mul(coef, ops[:i] + ops[i + 1:])))
            return out
        if kind == "pow":
            a, e = node[1], node[2]
            return [(a, self.mul(e, [self.pow(a, e - 1)]))]
        f, a = node[1], node[2]
        if f == "sin":
            d = self.fn("cos", a)
        elif f == "cos":
            d = self.mul(-1.0, [self.fn("sin", a)])
        elif f == "exp":
            d = name
        elif f == "log":
            d = self.pow(a, -1.0)
        elif f == "tan":
            d = self.add([(1.0, self.pow(name, 2.0))], 1.0)
        elif f == "sinh":
            d = self.fn("cosh", a)
        elif f == "cosh":
            d = self.fn("sinh", a)
        elif f == "tanh":
            d = self.add([(-1.0, self.pow(name, 2.0))], 1.0)
        elif f == "Abs":  # not differentiable at 0; the subgradient sign(0) = 0 is used there
            d = self.fn("sign", a)
        elif f == "sign":
            d = 0.0
        elif f in ("asin", "acos"):
            d = self.pow(self.add([(-1.0, self.pow(a, 2.0))], 1.0), -0.5)
            d = d if f == "asin" else self.mul(-1.0, [d])
        else:  # atan
            d = self.pow(self.add([(1.0, self.pow(a, 2.0))], 1.0), -1.0)
        return [(a, d)]

    # -- forward mode
    def ensure_tangents(self, targets):
        """Tangents of the targets (and what they need), computed in dependency order."""
        stack = [t for t in targets if isinstance(t, str)]
        while stack:
            n = stack[-1]
            if n in self.tan:
                stack.pop()
                continue
            node = self.nodes[n]
            args = [a for _, a in node[1]] if node[0] == "add" else list(node[2]) if node[0] == "mul" else [
                node[1] if node[0] == "pow" else node[2]]
            pending = [a for a in args if isinstance(a, str) and a not in self.tan]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            acc: dict = {}
            for a, p in self.partials(n):
                if isinstance(a, float) or isinstance(p, float) and p == 0:  # noqa: SIM114
                    continue
                for k, t in self.tan[a].items():
                    acc.setdefault(k, []).append((1.0, self.mul(1.0, [p, t])))
            tn = {}
            for k, terms in acc.items():
                v = self.add(terms)
                if not (isinstance(v, float) and v == 0):
                    tn[k] = v
            self.tan[n] = tn

    def tangent(self, op) -> dict:
        if isinstance(op, float):
            return {}
        self.ensure_tangents([op])
        return self.tan[op]

    # -- reverse mode
    def gradient(self, seeds, inputs):
        """d(sum_k seed_k * out_k)/d inputs; ``seeds`` is a list of (output operand, seed operand)."""
        index = {n: i for i, n in enumerate(self.order)}
        bars: dict = {}
        for out, seed in seeds:
            if isinstance(out, str) and self.tan.get(out):
                bars.setdefault(out, []).append((1.0, seed))
        pending = sorted((n for n in bars if n in self.nodes), key=index.__getitem__)
        # Visit nodes from the last to the first that holds an adjoint; only those with inputs
        # below them matter (tan non-empty).
        import heapq

        heap = [-index[n] for n in pending]
        heapq.heapify(heap)
        done = set()
        while heap:
            i = -heapq.heappop(heap)
            n = self.order[i]
            if n in done:
                continue
            done.add(n)
            bar = self.add(bars.pop(n))
            if isinstance(bar, float) and bar == 0:
                continue
            for a, p in self.partials(n):
                if isinstance(a, float) or not self.tan.get(a):
                    continue
                bars.setdefault(a, []).append((1.0, self.mul(1.0, [bar, p])))
                if a in self.nodes and a not in done:
                    heapq.heappush(heap, -index[a])
        return [self.add(bars.get(z, [])) for z in inputs]

    # -- emission
    def needed(self, outputs):
        need, stack = set(), [o for o in outputs if isinstance(o, str)]
        while stack:
            n = stack.pop()
            if n in need or n not in self.nodes:
                continue
            need.add(n)
            node = self.nodes[n]
            if node[0] == "add":
                stack.extend(a for _, a in node[1])
            elif node[0] == "mul":
                stack.extend(node[2])
            elif node[0] == "pow":
                stack.append(node[1])
            else:
                stack.append(node[2])
        return [n for n in self.order if n in need]

    def code(self, n) -> str:
        node = self.nodes[n]
        kind = node[0]
        if kind == "add":
            parts = []
            for c, a in node[1]:
                s = a if c == 1 else f"-{a}" if c == -1 else f"{c!r}*{a}"
                parts.append(s)
            if node[2] != 0:
                parts.append(repr(node[2]))
            return " + ".join(parts).replace("+ -", "- ")
        if kind == "mul":
            body = "*".join(node[2])
            return body if node[1] == 1 else f"-{body}" if node[1] == -1 else f"{node[1]!r}*{body}"
        if kind == "pow":
            a, e = node[1], node[2]
            if e == 2:
                return f"{a}*{a}"
            if e == -1:
                return f"1.0/{a}"
            if e == 0.5:
                return f"sqrt({a})"
            if e == -0.5:
                return f"1.0/sqrt({a})"
            if e == int(e):
                return f"{a}**{int(e)}"
            return f"{a}**{e!r}"
        return f"{_FN[node[1]]}({node[2]})"


def lower(tape: Tape, expr, names: dict, memo: dict, fname: str):
    """A SymPy expression as a tape operand (subtrees already lowered are shared)."""
    import sympy

    hit = memo.get(expr)
    if hit is not None:
        return hit
    if expr.is_Symbol:
        out = names[expr]
    elif expr.is_Number:
        if not expr.is_finite or expr.is_complex and not expr.is_extended_real:
            raise OcframeError(f"family '{fname}': the expressions contain the non-finite number {expr}")
        out = float(expr)
    elif expr.is_Add:
        terms, const = [], 0.0
        for arg in expr.args:
            c, rest = arg.as_coeff_Mul()
            terms.append((float(c), lower(tape, rest, names, memo, fname)))
        out = tape.add(terms, const)
    elif expr.is_Mul:
        c, rest = expr.as_coeff_Mul()
        factors = rest.args if rest.is_Mul else (rest,)
        out = tape.mul(float(c), [lower(tape, f, names, memo, fname) for f in factors])
    elif expr.is_Pow:
        b, e = expr.args
        if e.is_Number:
            out = tape.pow(lower(tape, b, names, memo, fname), float(e))
        else:  # b**e = exp(e log b)
            lb = tape.fn("log", lower(tape, b, names, memo, fname))
            out = tape.fn("exp", tape.mul(1.0, [lower(tape, e, names, memo, fname), lb]))
    elif isinstance(expr, sympy.exp):
        out = tape.fn("exp", lower(tape, expr.args[0], names, memo, fname))
    elif isinstance(expr, sympy.Function) and type(expr).__name__ in _FN and len(expr.args) == 1:
        out = tape.fn(type(expr).__name__, lower(tape, expr.args[0], names, memo, fname))
    else:
        raise OcframeError(
            f"family '{fname}': cannot compile {type(expr).__name__} ({expr}); supported: +, *, powers, "
            f"{', '.join(_FN)}; rewrite the expression with those")
    memo[expr] = out
    return out
