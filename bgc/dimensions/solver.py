"""Unit inference as the solution of equations between units.

Every quantity of a model whose unit may be unknown is a *variable*.  What the model says becomes
*requirements* ``unit(lhs) == unit(rhs)`` between *forms*: a known unit times a product of
variables raised to rational powers (``e / R_f`` is ``V * R_f^-1`` once the effort is known).  In
the exponents of the base dimensions every requirement is linear, so a requirement with a single
unknown variable determines it, and one with none is checked.  Plain equalities (the efforts of
the bonds at a 0-junction) join variables into one class first (union-find), so a junction of a
thousand bonds costs a thousand steps, not a million.

Propagation visits each requirement once per variable that becomes known in it: linear in the size
of the model.  A requirement that still has two unknowns at the end is not an error: the model
leaves those units open (gradual checking).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from fractions import Fraction

from ..diagnostics import Note, Span
from ..units import DIMENSIONLESS, Unit

__all__ = ["Form", "FREE", "Site", "Solver", "Conflict", "constant", "variable", "TIERS"]


@dataclass(frozen=True)
class Form:
    """The unit of an expression: ``const * prod(var_i ^ k_i)``; or ``free``, a bare number.

    A number written in a sum or alone (``t - 2.5``, ``init x = 0``) takes the unit its place needs,
    so it constrains nothing; a number that multiplies is a dimensionless coefficient.  ``log`` is
    the logarithmic part of a sum of logarithms: ``log(a) - log(b)`` is dimensionless with ``log``
    the form of ``a / b``, which must itself be dimensionless where the sum is used.
    """

    const: Unit
    terms: tuple[tuple[int, Fraction], ...] = ()
    free: bool = False
    log: Form | None = None
    numeric: bool = False  # a number other than 1 multiplies in it (60/(2*pi)): it may convert a scale

    def __mul__(self, other: Form) -> Form:
        numeric = self.numeric or other.numeric
        if not other.terms and not other.const.names and not other.const.dims:
            return Form(self.const, self.terms, numeric=numeric) if self.free or numeric != self.numeric else self
        if not self.terms and not self.const.names and not self.const.dims:
            return Form(other.const, other.terms, numeric=numeric) if other.free or numeric != other.numeric \
                else other
        return Form(self.const * other.const, _merge(self.terms, other.terms), numeric=numeric)

    def __truediv__(self, other: Form) -> Form:
        return self * other ** -1

    def __pow__(self, exponent) -> Form:
        k = exponent if isinstance(exponent, int) else Fraction(exponent)
        if k == 1 or self.free:
            return self
        return Form(self.const ** k, tuple((v, e * k) for v, e in self.terms if e * k), numeric=self.numeric)

    def plain(self) -> Form:
        """The form without its logarithmic part."""
        return Form(self.const, self.terms, self.free, numeric=self.numeric) if self.log is not None else self


FREE = Form(DIMENSIONLESS, (), free=True)


def constant(unit: Unit) -> Form:
    return Form(unit)


def variable(index: int) -> Form:
    return Form(DIMENSIONLESS, ((index, 1),))


def _merge(a, b):
    if not a:
        return b
    if not b:
        return a
    merged = dict(a)
    for v, e in b:
        merged[v] = merged.get(v, 0) + e
    return tuple((v, e) for v, e in merged.items() if e)


@dataclass
class Site:
    """Where a requirement comes from and how to word it: ``unit mismatch in <what>``.

    ``span`` is computed on demand (``locate``), since only the sites of errors need one.
    ``owner`` groups the requirements of one declaration or element: a mismatch is reported once
    per owner.
    """

    what: str
    locate: Callable[[], Span | None]
    owner: str = ""
    notes: tuple[Note, ...] = ()
    kind: str = ""  # what the requirement is: "declared", "relation", "modulus", "sum", ...

    @property
    def span(self) -> Span | None:
        return self.locate()


@dataclass
class _Requirement:
    lhs: Form
    rhs: Form
    site: Site
    terms: dict[int, Fraction] = field(default_factory=dict)  # by class root, lhs minus rhs
    const: Unit = DIMENSIONLESS  # lhs.const / rhs.const
    done: bool = False


#: How much a requirement of each kind is trusted to determine a unit (0 most): see ``_propagate``.
_TIER = {"declared": 0, "source": 1, "energy": 1, "parameter": 1, "value": 2, "constraint": 2, "ratio": 3,
         "law": 3, "modulus": 4, **dict.fromkeys(("sum", "same", "compare", "argument", "exponent", "base", "log"), 5)}
TIERS = 6


@dataclass(frozen=True)
class Conflict:
    """A requirement whose two sides have different dimensions once every unit in it is known."""

    site: Site
    expected: Unit | None  # None where the unknowns cancel: then the sides differ by ``residual``
    got: Unit | None
    variables: tuple[int, ...]
    residual: Unit = DIMENSIONLESS  # lhs / rhs
    unknown: tuple[int, ...] = ()  # the classes (roots) in it that no requirement determines


@dataclass(frozen=True)
class Link:
    """Why two variables are one class: the junction (or other relation) that equates them."""

    a: int
    b: int
    why: str
    span: Span | None


class Solver:
    """Variables, equalities and requirements between units; ``solve`` infers and checks them."""

    def __init__(self) -> None:
        self.labels: list[str] = []
        self._parent: list[int] = []
        self.value: dict[int, Unit] = {}  # by class root
        self.origin: dict[int, tuple[Site, int]] = {}  # by root: the site that set it, and for which variable
        self.links: list[Link] = []
        self._requirements: list[_Requirement] = []
        self.conflicts: list[Conflict] = []
        self.implied: list[Conflict] = []  # mismatches of nothing the model declares: see ``_check``
        self.unsettled: set[int] = set()  # roots whose inferred unit such a mismatch makes meaningless
        #: roots whose unit was solved through a number (or from such a unit): the dimension holds, but
        #: the number may convert the scale (n = f * 60/(2*pi) in rpm makes f rad/s, not rpm)
        self.unscaled: set[int] = set()
        self._poisoned: set[int] = set()
        self._derived: dict[int, list[int]] = {}  # root -> roots whose unit was solved from it
        self._parents: dict[int, list[int]] = {}  # root -> roots its unit was solved from

    # -- building --
    def new(self, label: str) -> int:
        self.labels.append(label)
        self._parent.append(len(self._parent))
        return len(self._parent) - 1

    def find(self, v: int) -> int:
        parent = self._parent
        root = v
        while parent[root] != root:
            root = parent[root]
        while parent[v] != root:
            parent[v], v = root, parent[v]
        return root

    def same(self, a: int, b: int, why: str, span: Span | None) -> None:
        """``a`` and ``b`` have one unit (the efforts of two bonds at a 0-junction)."""
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self._parent[rb] = ra
            self.links.append(Link(a, b, why, span))

    def require(self, lhs: Form, rhs: Form, site: Site) -> None:
        """``lhs`` and ``rhs`` have one dimension; a bare number on either side asks nothing."""
        if lhs.free or rhs.free:
            return
        self._requirements.append(_Requirement(lhs.plain(), rhs.plain(), site))

    # -- values --
    def unit_of(self, v: int) -> Unit | None:
        return self.value.get(self.find(v))

    def settled_unit(self, v: int) -> Unit | None:
        """The unit of ``v`` as a result: None if a mismatch of undeclared units made it meaningless,
        or if its scale is not 1 and came through a number (its dimension is known, its scale not)."""
        root = self.find(v)
        unit = self.value.get(root)
        if root in self.unsettled:
            return None
        if unit is not None and root in self.unscaled and not unit.same_scale(DIMENSIONLESS):
            return None
        return unit

    def evaluate(self, form: Form) -> Unit | None:
        """The unit of ``form`` if every variable in it is known."""
        unit = form.const
        for v, k in form.terms:
            known = self.unit_of(v)
            if known is None:
                return None
            unit = unit * known ** k
        return unit

    def poisoned(self, variables: Iterable[int]) -> bool:
        return any(self.find(v) in self._poisoned for v in variables)

    def set_default(self, v: int, unit: Unit, site: Site, from_: Iterable[int] = ()) -> None:
        """Give the unknown ``v`` a unit that no requirement determines (a bond's power)."""
        root = self.find(v)
        self.value[root] = unit
        self.origin[root] = (site, v)
        self._known(root, [self.find(other) for other in from_])

    # -- solving --
    def solve(self, hooks: Iterable[tuple[int, Callable[[list[int]], bool]]] = ()) -> None:
        """Propagate known units through the requirements; record the conflicts found.

        ``hooks`` are (tier, hook) pairs: when every requirement below ``tier`` has been used, the
        hook may give units that no requirement determines (``set_default``), told which classes
        became known since it last ran; it returns whether it gave any.
        """
        self._users: dict[int, list[int]] = {}
        for index, r in enumerate(self._requirements):
            terms: dict[int, Fraction] = {}
            for form, sign in ((r.lhs, 1), (r.rhs, -1)):
                for v, k in form.terms:
                    root = self.find(v)
                    terms[root] = terms.get(root, 0) + sign * k
            r.terms = {v: k for v, k in terms.items() if k}
            r.const = r.lhs.const / r.rhs.const
            for v in r.terms:
                self._users.setdefault(v, []).append(index)
        self._hooks = sorted(hooks, key=lambda h: h[0])
        self._fresh: dict[int, list[int]] = {id(h): [] for _, h in self._hooks}
        self._hooks_run: set[int] = set()
        self._queues = [deque() for _ in range(TIERS)]
        for index in range(len(self._requirements)):
            self._push(index)
        self._propagate()

    def _push(self, index: int, tier: int | None = None) -> None:
        self._queues[_TIER[self._requirements[index].site.kind] if tier is None else tier].append(index)

    def _propagate(self) -> None:
        """Solve and check requirements until nothing changes, the best evidence first.

        Declared units come first, then what defines a bond's variables (sources, the integral of a
        storage's flow, parameter values), then what observes them (outputs, signals, der,
        source-sensor constraints), then the laws of one-ports, then the moduli of two-ports (which
        carry a mistake from one domain into another), last what expressions merely imply (the terms
        of a sum).  So with ``e = q + q^3`` and a known flow, q is the flow's integral and the sum is
        wrong, not the flow; and a transformer whose modulus is wrong is blamed, not the mass behind it.
        """
        requirements, value, queues = self._requirements, self.value, self._queues
        first_hook = self._hooks[0][0] if self._hooks else TIERS
        while True:
            tier = 0
            while tier < TIERS and not queues[tier]:
                tier += 1
            if tier >= first_hook and self._run_hooks(tier):
                continue
            if tier == TIERS:
                return
            index = queues[tier].popleft()
            r = requirements[index]
            if r.done:
                continue
            unknown = [v for v in r.terms if v not in value]
            if len(unknown) > 1:
                continue
            if unknown and abs(r.terms[unknown[0]]) != 1 and tier < TIERS - 1:
                self._push(index, TIERS - 1)  # a root (q^2 = ...) waits for what the model states
                continue
            r.done = True
            if not unknown:
                self._check(r)
                continue
            v = unknown[0]
            value[v] = self._solve_for(r, v)
            self.origin[v] = (r.site, self._variable_in(r, v))
            if r.lhs.numeric or r.rhs.numeric:
                self.unscaled.add(v)
            self._known(v, [other for other in r.terms if other != v])

    def _known(self, root: int, sources: Iterable[int]) -> None:
        """``root`` has a unit now, solved from ``sources``: requeue its requirements, tell the hooks."""
        sources = list(sources)
        self._parents[root] = sources
        if any(other in self.unscaled for other in sources):
            self.unscaled.add(root)
        for other in sources:
            self._derived.setdefault(other, []).append(root)
        for fresh in self._fresh.values():
            fresh.append(root)
        for user in self._users.get(root, ()):
            self._push(user)

    def _run_hooks(self, tier: int) -> bool:
        """Run the hooks whose tier is reached; True if one of them gave a unit."""
        for hook_tier, hook in self._hooks:
            if hook_tier > tier:
                break
            fresh = self._fresh[id(hook)]
            if not fresh and id(hook) in self._hooks_run:
                continue  # nothing new since it last ran
            self._fresh[id(hook)] = []
            self._hooks_run.add(id(hook))
            if hook(fresh):
                return True
        return False

    def _solve_for(self, r: _Requirement, v: int) -> Unit:
        """The unit of ``v`` that makes ``r`` hold: ``v^k * rest == 1``."""
        rest = DIMENSIONLESS
        for other, k in r.terms.items():
            if other != v:
                rest = rest * self.value[other] ** k
        return (rest * r.const) ** (Fraction(-1) / r.terms[v])

    def _variable_in(self, r: _Requirement, root: int) -> int:
        for v, _ in r.lhs.terms + r.rhs.terms:
            if self.find(v) == root:
                return v
        return root

    def _check(self, r: _Requirement) -> None:
        residual = r.const
        for v, k in r.terms.items():
            residual = residual * self.value[v] ** k
        if residual.dimensionless:
            return
        variables = tuple(v for v, _ in r.lhs.terms + r.rhs.terms)
        if self.poisoned(variables):
            return
        unknown = tuple(dict.fromkeys(root for v in variables if (root := self.find(v)) not in self.value))
        conflict = Conflict(r.site, self.evaluate(r.lhs), self.evaluate(r.rhs), variables, residual, unknown)
        if not self._rests_on_a_declaration(variables):
            self.implied.append(conflict)
            self.unsettled |= self.poison(variables)
            return
        self.poison(variables, also=r.lhs.terms[0][0] if r.site.kind in ("value", "parameter") and r.lhs.terms
                    else None)
        self.conflicts.append(conflict)

    def _rests_on_a_declaration(self, variables: Iterable[int]) -> bool:
        """Whether a unit the model declares takes part in a mismatch of these variables.

        Without one, the mismatch is between units that only the time's second implies (in
        ``der(x) = 1 - x`` the sides differ by 1/s whatever x's unit; ``der(x) = exp(x)`` makes x a
        number of seconds, which exp cannot take): a model that declares no unit is not checked
        (gradual checking, as Modelica tools treat a quantity without a unit), and ``--strict-units``
        reports it as a warning."""
        seen: set[int] = set()
        stack = [self.find(v) for v in variables]
        while stack:
            root = stack.pop()
            if root in seen:
                continue
            seen.add(root)
            if self._declared(root):
                return True
            stack.extend(self._parents.get(root, ()))
        return False

    def poison(self, variables: Iterable[int], also: int | None = None) -> set[int]:
        """Report no more mismatches of these variables' inferred units: one mistake, one error.

        A declared unit is not suspect, so its variable stays checked -- unless it is ``also``, the
        quantity whose own value disagrees with its declaration.  Every unit inferred on the way to
        the mismatch is suspect, and so is whatever was inferred from it."""
        suspects = [self.find(also)] if also is not None else []
        suspects += [self.find(v) for v in variables if not self._declared(self.find(v))]
        ancestors, stack = set(), list(suspects)
        while stack:  # what their units were inferred from, back to the declarations
            root = stack.pop()
            if root not in ancestors:
                ancestors.add(root)
                stack.extend(p for p in self._parents.get(root, ()) if not self._declared(p))
        stack, poisoned = list(ancestors), set()
        while stack:  # and everything inferred from those
            root = stack.pop()
            if root not in self._poisoned:
                self._poisoned.add(root)
                poisoned.add(root)
                stack.extend(self._derived.get(root, ()))
        return poisoned

    def parents(self, root: int) -> list[int]:
        """The classes whose units the unit of ``root`` was solved from."""
        return list(self._parents.get(root, ()))

    def _declared(self, root: int) -> bool:
        origin = self.origin.get(root)
        return origin is not None and origin[0].kind == "declared"

    # -- explanations --
    def path(self, a: int, b: int) -> list[Link]:
        """The links that make ``a`` and ``b`` one class, in order (breadth-first; errors only)."""
        if a == b:
            return []
        adjacent: dict[int, list[tuple[int, Link]]] = {}
        for link in self.links:
            adjacent.setdefault(link.a, []).append((link.b, link))
            adjacent.setdefault(link.b, []).append((link.a, link))
        previous: dict[int, tuple[int, Link]] = {}
        queue, seen = deque([a]), {a}
        while queue:
            node = queue.popleft()
            if node == b:
                break
            for other, link in adjacent.get(node, ()):
                if other not in seen:
                    seen.add(other)
                    previous[other] = (node, link)
                    queue.append(other)
        steps = []
        node = b
        while node in previous:
            node, link = previous[node]
            steps.append(link)
        return steps[::-1]
