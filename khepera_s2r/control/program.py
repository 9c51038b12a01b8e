"""GP programs of the neurogenetic controller (Lee & Zhang): trees stored as DEAP-style flat
prefix tuples of node codes, their S-expression text, random generation and variation, and two
interpreters that agree step for step.

Symbols. Node code ``c`` indexes ``SYMBOLS = FUNCTIONS + TERMINALS``: the conditions IOL IOR IOF IOB
ITL ITR ITF ITB (codes 0..7, each the index of its perceptron detector), PROG2 (8), then the
terminals TL TR MF RM ST. An *action code* is a terminal's index in ``TERMINALS`` (0..4).
Every function takes two children. A lone terminal has depth 1; ``MAX_DEPTH`` is the paper's 10.

Actions (wheel speeds in robot units, derived from the profile's ``command_max_units`` c = 10, the
paper's motor range): MF = (c, c), the top speed; TL = (-c//2, c//2) and TR = (c//2, -c//2) turn in
place at half speed; ST = (0, 0); RM draws each wheel uniformly from the integers -c..c as
``floor(u * (2c + 1)) - c`` from a uniform u in [0, 1) supplied by the caller. The caller draws the two
uniforms every step whatever the action, so the random stream a run consumes does not depend on what
its program chose, and a batched run and a single run with one seed stay in lockstep.

Execution (Koza's artificial ant): the tree runs from the root again and again; each terminal is
one move step; a condition reads the current frame's decision; PROG2 runs its first child, then its
second. ``Cursor`` walks the tree (the reference semantics). ``compile_program`` turns a program
into a finite-state machine: after a terminal the continuation is fixed by the tree (the nearest
pending PROG2 second child, else the root), so the next terminal depends only on (terminal just
run, 8-bit decision mask). ``CompiledBatch`` steps a population of such machines with one fancy
index. Mask bit k is the decision of ``CONDITIONS[k]``.
"""

from __future__ import annotations

import math
import re
from bisect import bisect_right
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Sequence

import numpy as np
from ..compiled import jit

from ..errors import InputError
from ..files import Fields, load_json
from ..robot import profile

CONDITIONS = ("IOL", "IOR", "IOF", "IOB", "ITL", "ITR", "ITF", "ITB")
FUNCTIONS = CONDITIONS + ("PROG2",)
TERMINALS = ("TL", "TR", "MF", "RM", "ST")
SYMBOLS = FUNCTIONS + TERMINALS
MAX_DEPTH = 10

_NF, _NT = len(FUNCTIONS), len(TERMINALS)
_PROG2 = FUNCTIONS.index("PROG2")
_RM = TERMINALS.index("RM")
_CODE = {s: i for i, s in enumerate(SYMBOLS)}

_C = profile().command_max_units
TERMINAL_SPEEDS: dict[str, tuple[int, int] | None] = {
    "TL": (-(_C // 2), _C // 2), "TR": (_C // 2, -(_C // 2)), "MF": (_C, _C),
    "RM": None,  # random: see wheel_speeds
    "ST": (0, 0)}
_SPEEDS = np.array([TERMINAL_SPEEDS[t] or (0, 0) for t in TERMINALS], dtype=np.int64)


def wheel_speeds(action_code: int, u_left: float, u_right: float) -> tuple[int, int]:
    """Wheel speeds for one action; ``u_left``/``u_right`` in [0, 1) are used only by RM."""
    if action_code == _RM:
        return (min(math.floor(u_left * (2 * _C + 1)), 2 * _C) - _C,
                min(math.floor(u_right * (2 * _C + 1)), 2 * _C) - _C)
    left, right = _SPEEDS[action_code]
    return int(left), int(right)


def wheel_speeds_batch(action_codes: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``wheel_speeds`` over N robots: codes (N,), uniforms (N, 2) -> int64 speeds (N, 2)."""
    return _wheel_speeds(np.asarray(action_codes), np.asarray(u, dtype=np.float64), _SPEEDS, _RM, _C)


@jit
def _speed(code, u, speeds, rm, c, side):
    """One wheel's speed for an action code: the table's, or for RM uniform in -c..c from u."""
    if code == rm:
        return np.int64(min(np.floor(u * (2 * c + 1)), 2 * c) - c)
    return speeds[code, side]


@jit
def _wheel_speeds(codes, u, speeds, rm, c):
    out = np.empty((codes.shape[0], 2), np.int64)
    for k in range(codes.shape[0]):
        for side in range(2):
            out[k, side] = _speed(codes[k], u[k, side], speeds, rm, c, side)
    return out


def decision_mask(decisions: np.ndarray) -> np.ndarray:
    """Pack bool decisions (..., 8), ordered like CONDITIONS, into uint8 masks (...)."""
    return np.packbits(np.asarray(decisions, dtype=bool), axis=-1, bitorder="little")[..., 0]


_LEXEME = re.compile(r"\s+|;[^\n]*|\(|\)|[^\s();]+")


@dataclass(frozen=True)
class Program:
    """A GP tree: node codes (indices into SYMBOLS) in prefix order. Immutable and hashable."""

    nodes: tuple[int, ...]

    def __post_init__(self):
        nodes = tuple(int(c) for c in self.nodes)
        object.__setattr__(self, "nodes", nodes)
        need = 1
        for k, c in enumerate(nodes):
            if not 0 <= c < len(SYMBOLS) or need == 0:
                raise ValueError(f"not a prefix tree: node {k} = {c} in {nodes}")
            need += 1 if c < _NF else -1
        if need:
            raise ValueError(f"not a prefix tree: {need} subtree(s) missing in {nodes}")

    @cached_property
    def _shape(self) -> tuple[list[int], list[int], list[int]]:
        """(subtree end, subtree height, node depth) for every node."""
        n = len(self.nodes)
        ends, heights, stack = [0] * n, [0] * n, []
        for i in range(n - 1, -1, -1):  # children sit right of their parent, so go right to left
            if self.nodes[i] >= _NF:
                ends[i], heights[i] = i + 1, 1
            else:
                a, b = stack.pop(), stack.pop()
                ends[i], heights[i] = ends[b], 1 + max(heights[a], heights[b])
            stack.append(i)
        depths = [1] * n
        for i in range(n):
            if self.nodes[i] < _NF:
                depths[i + 1] = depths[ends[i + 1]] = depths[i] + 1
        return ends, heights, depths

    def subtree_end(self, i: int) -> int:
        """Index one past the subtree that starts at node ``i``."""
        return self._shape[0][i]

    @property
    def depth(self) -> int:
        return self._shape[1][0]

    @property
    def size(self) -> int:
        return len(self.nodes)

    def __len__(self) -> int:
        return len(self.nodes)

    def __str__(self) -> str:
        out, open_args = [], []  # open_args: children still to come for each open '('
        for c in self.nodes:
            if c < _NF:
                out.append("(" + SYMBOLS[c])
                open_args.append(2)
                continue
            out.append(SYMBOLS[c])
            while open_args:  # a subtree is complete: close every parent it completes
                open_args[-1] -= 1
                if open_args[-1]:
                    break
                open_args.pop()
                out[-1] += ")"
        return " ".join(out)

    @classmethod
    def parse(cls, text: str, where: str = "<text>", max_depth: int = MAX_DEPTH) -> "Program":
        """Parse an S-expression such as ``(IOL (IOF ST RM) (PROG2 MF TL))`` strictly; errors are
        ``InputError`` naming ``where:line:column`` and the problem."""
        return cls(_Parser(text, where, max_depth).program())

    @classmethod
    def load(cls, path: str | Path) -> "Program":
        """A program from a ``.sexp`` text file or a ``.json`` champion file (its ``"program"``)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            return cls.parse(Fields(load_json(path), path).string("program"), f"{path}[program]")
        if suffix != ".sexp":
            raise InputError(path, "expected a .sexp program or a .json champion file")
        try:
            return cls.parse(path.read_text(encoding="utf-8"), str(path))
        except OSError as e:
            raise InputError(path, e.strerror or str(e)) from None
        except UnicodeDecodeError:
            raise InputError(path, "not UTF-8 text") from None


class _Parser:
    """A strict recursive-descent reader of one program's S-expression."""

    def __init__(self, text: str, where: str, max_depth: int):
        self.text, self.where, self.max_depth = text, where, max_depth
        self.line_starts = [0] + [m.end() for m in re.finditer("\n", text)]
        self.tokens = [(m.group(), m.start()) for m in _LEXEME.finditer(text)
                       if not (m.group().isspace() or m.group().startswith(";"))]
        self.k = 0
        self.nodes: list[int] = []

    def fail(self, pos: int, problem: str):
        line = bisect_right(self.line_starts, pos)
        raise InputError(f"{self.where}:{line}:{pos - self.line_starts[line - 1] + 1}", problem)

    def program(self) -> tuple[int, ...]:
        if not self.tokens:
            self.fail(len(self.text), "empty program")
        self.expr(1)
        if self.k < len(self.tokens):
            tok, pos = self.tokens[self.k]
            self.fail(pos, f"trailing text after the program: '{tok}'")
        return tuple(self.nodes)

    def next(self, opened_at: int) -> tuple[str, int]:
        if self.k == len(self.tokens):
            self.fail(opened_at, "'(' is never closed")
        self.k += 1
        return self.tokens[self.k - 1]

    def peek(self, opened_at: int) -> tuple[str, int]:
        tok = self.next(opened_at)
        self.k -= 1
        return tok

    def symbol(self, tok: str, pos: int) -> int:
        if tok not in _CODE:
            hint = " (symbols are upper case)" if tok.upper() in _CODE else (
                f" (expected one of {' '.join(SYMBOLS)})")
            self.fail(pos, f"unknown symbol '{tok}'{hint}")
        return _CODE[tok]

    def expr(self, depth: int) -> None:
        tok, pos = self.tokens[self.k]
        if depth > self.max_depth:
            self.fail(pos, f"program deeper than the maximum depth {self.max_depth}")
        self.k += 1
        if tok == ")":
            self.fail(pos, "unexpected ')'")
        if tok != "(":
            if tok in _CODE and _CODE[tok] < _NF:
                self.fail(pos, f"function {tok} needs parentheses and 2 arguments: ({tok} a b)")
            self.nodes.append(self.symbol(tok, pos))
            return
        head, hpos = self.next(pos)
        if head in "()":
            self.fail(hpos, f"expected a function name after '(', got '{head}'")
        code = self.symbol(head, hpos)
        if code >= _NF:
            self.fail(hpos, f"terminal {head} takes no arguments; write it without parentheses")
        self.nodes.append(code)
        for got in range(2):
            tok, tpos = self.peek(pos)
            if tok == ")":
                self.fail(tpos, f"{head} needs 2 arguments, got {got}")
            self.expr(depth + 1)
        tok, tpos = self.next(pos)
        if tok != ")":
            self.fail(tpos, f"{head} takes 2 arguments, got more")


# --- random generation and variation -------------------------------------------------------------

def _grow(rng: np.random.Generator, max_depth: int, full: bool, root_function: bool) -> list[int]:
    out: list[int] = []

    def build(left: int, root: bool) -> None:
        if left <= 1:
            code = _NF + int(rng.integers(_NT))
        elif full or root:
            code = int(rng.integers(_NF))
        else:
            code = int(rng.integers(_NF + _NT))
        out.append(code)
        if code < _NF:
            build(left - 1, False)
            build(left - 1, False)

    build(max_depth, root_function)
    return out


def random_program(rng: np.random.Generator, max_depth: int, method: str = "grow") -> Program:
    """Koza's generators: the root is a function (when max_depth > 1); "full" uses functions down
    to max_depth, "grow" picks uniformly among all symbols until max_depth forces terminals."""
    if method not in ("grow", "full") or max_depth < 1:
        raise ValueError(f"need method 'grow' or 'full' and max_depth >= 1, got {method!r}, {max_depth}")
    return Program(tuple(_grow(rng, max_depth, method == "full", root_function=True)))


def ramped_half_and_half(rng: np.random.Generator, n: int, min_depth: int = 2,
                         max_depth: int = 6) -> list[Program]:
    """n programs, consecutive pairs (grow, full) cycling over depths min_depth..max_depth."""
    depths = range(min_depth, max_depth + 1)
    return [random_program(rng, depths[(i // 2) % len(depths)], ("grow", "full")[i % 2])
            for i in range(n)]


def _point(p: Program, rng: np.random.Generator) -> int:
    """Koza's choice: an internal node with probability 0.9 (when there is one), else a leaf."""
    internal = [i for i, c in enumerate(p.nodes) if c < _NF]
    if internal and rng.random() < 0.9:
        return internal[int(rng.integers(len(internal)))]
    leaves = [i for i, c in enumerate(p.nodes) if c >= _NF]
    return leaves[int(rng.integers(len(leaves)))]


_TRIES = 20  # point choices tried before an operator gives up and returns its parents


def crossover(a: Program, b: Program, rng: np.random.Generator,
              max_depth: int = MAX_DEPTH) -> tuple[Program, Program]:
    """Subtree crossover; parents come back unchanged if no pair of points tried within
    ``_TRIES`` gives two children within ``max_depth``."""
    for _ in range(_TRIES):
        i, j = _point(a, rng), _point(b, rng)
        ei, ej = a.subtree_end(i), b.subtree_end(j)
        if (a._shape[2][i] - 1 + b._shape[1][j] > max_depth
                or b._shape[2][j] - 1 + a._shape[1][i] > max_depth):
            continue
        c = Program(a.nodes[:i] + b.nodes[j:ej] + a.nodes[ei:])
        d = Program(b.nodes[:j] + a.nodes[i:ei] + b.nodes[ej:])
        if c.depth <= max_depth and d.depth <= max_depth:
            return c, d
    return a, b


def mutate(p: Program, rng: np.random.Generator, max_depth: int = MAX_DEPTH,
           subtree_depth: int = 4) -> Program:
    """Replace a random subtree by a grown one of depth at most ``subtree_depth`` (it may be a
    lone terminal), keeping the result within ``max_depth``; ``p`` itself if that is impossible."""
    for _ in range(_TRIES):
        i = _point(p, rng)
        room = min(subtree_depth, max_depth - p._shape[2][i] + 1)
        if room < 1:
            continue
        new = _grow(rng, room, full=False, root_function=False)
        q = Program(p.nodes[:i] + tuple(new) + p.nodes[p.subtree_end(i):])
        if q.depth <= max_depth:
            return q
    return p


# --- interpreters ----------------------------------------------------------------------------------

class Cursor:
    """The reference interpreter: walks the tree from where it left off to the next terminal."""

    def __init__(self, program: Program):
        self.program = program
        self._stack: list[int] = []  # pending nodes; empty means restart at the root

    def next_action(self, decisions: Sequence[bool]) -> int:
        """The action code of the next terminal, deciding conditions on this frame's decisions."""
        if len(decisions) != len(CONDITIONS):
            raise ValueError(f"need {len(CONDITIONS)} decisions, got {len(decisions)}")
        nodes, ends, stack = self.program.nodes, self.program._shape[0], self._stack
        i = stack.pop() if stack else 0
        while nodes[i] < _NF:
            if nodes[i] == _PROG2:
                stack.append(ends[i + 1])
                i += 1
            else:
                i = i + 1 if decisions[nodes[i]] else ends[i + 1]
        return nodes[i] - _NF


_BITS = ((np.arange(256)[None, :] >> np.arange(8)[:, None]) & 1).astype(bool)  # (8, 256)


def compile_program(p: Program) -> tuple[np.ndarray, np.ndarray]:
    """The program as a state machine: ``next_state`` (S, 256) int32 and ``state_action`` (S,)
    int8. State 0 is the start (its action is -1, never returned); state s >= 1 is the s-th
    terminal in prefix order, just executed."""
    nodes, (ends, _, _) = p.nodes, p._shape
    state = {}
    for i, c in enumerate(nodes):
        if c >= _NF:
            state[i] = len(state) + 1
    # cont[i]: where the walk resumes once the subtree at i has run (0 = restart at the root)
    cont = [0] * len(nodes)
    for i, c in enumerate(nodes):
        if c == _PROG2:
            cont[i + 1], cont[ends[i + 1]] = ends[i + 1], cont[i]
        elif c < _NF:
            cont[i + 1] = cont[ends[i + 1]] = cont[i]
    # first[i][mask]: the state of the terminal reached from node i, built bottom-up
    first: list[np.ndarray | None] = [None] * len(nodes)
    for i in range(len(nodes) - 1, -1, -1):
        c = nodes[i]
        if c >= _NF:
            first[i] = np.full(256, state[i], dtype=np.int32)
        elif c == _PROG2:
            first[i] = first[i + 1]
        else:
            first[i] = np.where(_BITS[c], first[i + 1], first[ends[i + 1]])
    next_state = np.stack([first[0]] + [first[cont[i]] for i in state])
    state_action = np.array([-1] + [nodes[i] - _NF for i in state], dtype=np.int8)
    return next_state, state_action


class CompiledBatch:
    """Many compiled programs in one flat table, stepped together without a Python loop."""

    def __init__(self, programs: Sequence[Program]):
        tables = [compile_program(p) for p in programs]
        sizes = np.array([len(a) for _, a in tables], dtype=np.int64)
        self.offsets = (np.cumsum(sizes) - sizes).astype(np.int32)  # each program's start state
        # the empty pair keeps concatenate happy for an empty population
        self.next_state = np.concatenate([np.zeros((0, 256), dtype=np.int32)] + [
            ns + off for (ns, _), off in zip(tables, self.offsets)])
        self.state_action = np.concatenate([np.zeros(0, dtype=np.int8)] + [a for _, a in tables])

    def __len__(self) -> int:
        return len(self.offsets)

    def start(self) -> np.ndarray:
        """The start state of every program (N,)."""
        return self.offsets.copy()

    def step(self, states: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance every program one terminal under its decision mask: (new states, action codes)."""
        new = states.copy()
        return new, _advance(new, masks, self.next_state, self.state_action)

    def act(self, states: np.ndarray, masks: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``step`` with the states advanced in place, and the wheel speeds (N, 2) of the actions
        reached (``wheel_speeds_batch``, uniforms u (N, 2) for RM), in one compiled call."""
        out = np.empty((len(states), 2), np.int64)
        _act(states, masks, self.next_state, self.state_action, u, _SPEEDS, _RM, _C, out)
        return out


@jit
def _advance(states, masks, next_state, state_action):
    codes = np.empty(states.shape[0], np.int64)
    for k in range(states.shape[0]):
        states[k] = next_state[states[k], masks[k]]
        codes[k] = state_action[states[k]]
    return codes


@jit
def _act(states, masks, next_state, state_action, u, speeds, rm, c, out):
    codes = _advance(states, masks, next_state, state_action)
    for k in range(codes.shape[0]):
        for side in range(2):
            out[k, side] = _speed(codes[k], u[k, side], speeds, rm, c, side)
