"""Specifications: GR(1) formulas over surveillance predicates (Section II-C, CONTRACT §2).

::

    spec := [conj "->"] conj        assumptions -> guarantees
    conj := term ("&" term)*
    term := "G" atom | "GF" atom
    atom := "p" INT | "p_" INT | NAME | "!" NAME

Guarantees: ``G a`` (safety) and ``GF a`` (Büchi) with ``a`` a surveillance predicate
p_K (K >= 1) or an agent label, possibly negated. Assumptions: ``GF NAME`` with NAME a
target label, read at a belief state (a, B) as "B meets the label".
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from surveillance_synth.formats.errors import SpecError
from surveillance_synth.model.game import SurveillanceGame

_TOKEN = re.compile(r"\s*(?:(->)|(&)|(!)|([A-Za-z_][A-Za-z0-9_]*)|(\S))")
PREDICATE = re.compile(r"p_?([0-9]+)\Z")
#: Longest specification accepted (characters): far beyond any hand-written one.
MAX_SPEC_CHARS = 10_000
#: Digits of the largest K in ``pK`` (no game has a billion target locations).
MAX_K_DIGITS = 9


@dataclass(frozen=True)
class Atom:
    """p_K (``k`` set, ``label`` None) or an agent label, possibly negated."""

    k: int | None = None
    label: str | None = None
    negated: bool = False

    def __str__(self) -> str:
        if self.k is not None:
            return f"p{self.k}"
        return ("!" if self.negated else "") + str(self.label)


@dataclass(frozen=True)
class Spec:
    """A parsed specification: assumptions -> safety and Büchi guarantees."""

    text: str
    assumptions: tuple[str, ...] = ()
    safety: tuple[Atom, ...] = ()
    buchi: tuple[Atom, ...] = field(default=())

    def __str__(self) -> str:
        guarantees = [f"G {a}" for a in self.safety] + [f"GF {a}" for a in self.buchi]
        body = " & ".join(guarantees) if guarantees else "true"
        if self.assumptions:
            return " & ".join(f"GF {n}" for n in self.assumptions) + " -> " + body
        return body

    def check_labels(self, game: SurveillanceGame) -> None:
        """Raise :class:`SpecError` if a label of the spec is not in ``game``."""
        for name in self.assumptions:
            if name not in game.target_labels:
                raise SpecError(
                    f"spec: unknown target label {name!r} in an assumption"
                    f" (target labels: {_names(game.target_labels)})"
                )
        for atom in (*self.safety, *self.buchi):
            if atom.label is not None and atom.label not in game.agent_labels:
                raise SpecError(
                    f"spec: unknown agent label {atom.label!r}"
                    f" (agent labels: {_names(game.agent_labels)})"
                )


def _names(labels: Mapping[str, object]) -> str:
    return ", ".join(sorted(labels)) or "none"


def _tokenize(text: str) -> list[str]:
    tokens = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # only trailing whitespace is left
            break
        if m.group(5) is not None:
            raise SpecError(f"spec: unexpected character {m.group(5)!r} at column {m.start(5) + 1}")
        tokens.append(next(g for g in m.groups() if g is not None))
        pos = m.end()
    return tokens


class _Parser:
    def __init__(self, text: str) -> None:
        self.tokens = _tokenize(text)
        self.i = 0

    def peek(self) -> str | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> str:
        tok = self.peek()
        if tok is None:
            raise SpecError("spec: unexpected end, expected more")
        self.i += 1
        return tok

    def conj(self) -> list[tuple[str, Atom]]:
        terms = [self.term()]
        while self.peek() == "&":
            self.take()
            terms.append(self.term())
        return terms

    def term(self) -> tuple[str, Atom]:
        if self.peek() is None:
            raise SpecError("spec: unexpected end, expected 'G' or 'GF'")
        op = self.take()
        if op not in ("G", "GF"):
            raise SpecError(f"spec: unexpected token {op!r}, expected 'G' or 'GF'")
        return op, self.atom(op)

    def atom(self, op: str) -> Atom:
        tok = self.peek()
        if tok is None:
            raise SpecError(f"spec: unexpected end after {op!r}, expected an atom")
        self.take()
        if tok == "!":
            name = self.peek()
            if name is None or not re.match(r"[A-Za-z_]", name) or name in ("G", "GF"):
                raise SpecError(f"spec: unexpected token {name!r} after '!', expected a label")
            self.take()
            if PREDICATE.match(name):
                raise SpecError(f"spec: '!{name}': a surveillance predicate cannot be negated")
            return Atom(label=name, negated=True)
        if not re.match(r"[A-Za-z_]", tok) or tok in ("G", "GF"):
            raise SpecError(f"spec: unexpected token {tok!r} after {op!r}, expected an atom")
        m = PREDICATE.match(tok)
        if m:
            if len(m.group(1)) > MAX_K_DIGITS:
                raise SpecError(
                    f"spec: {tok[:16]!r}...: K has {len(m.group(1))} digits, at most {MAX_K_DIGITS}"
                )
            k = int(m.group(1))
            if k < 1:
                raise SpecError(f"spec: {tok!r}: a surveillance predicate needs K >= 1")
            return Atom(k=k)
        return Atom(label=tok)


def parse_spec(text: str) -> Spec:
    """Parse a specification (CONTRACT §2); errors name the offending token."""
    if not isinstance(text, str) or not text.strip():
        raise SpecError("spec: empty specification")
    if len(text) > MAX_SPEC_CHARS:
        raise SpecError(f"spec: {len(text)} characters, at most {MAX_SPEC_CHARS}")
    parser = _Parser(text)
    first = parser.conj()
    assumptions: list[tuple[str, Atom]] = []
    guarantees = first
    if parser.peek() == "->":
        parser.take()
        assumptions, guarantees = first, parser.conj()
    rest = parser.peek()
    if rest is not None:
        raise SpecError(f"spec: unexpected token {rest!r}, expected '&' or the end")
    names = []
    for op, atom in assumptions:
        if op != "GF" or atom.label is None or atom.negated:
            raise SpecError(f"spec: assumption '{op} {atom}' is not allowed, only 'GF NAME'")
        names.append(atom.label)
    safety = tuple(dict.fromkeys(a for op, a in guarantees if op == "G"))
    buchi = tuple(dict.fromkeys(a for op, a in guarantees if op == "GF"))
    return Spec(text=text, assumptions=tuple(dict.fromkeys(names)), safety=safety, buchi=buchi)
