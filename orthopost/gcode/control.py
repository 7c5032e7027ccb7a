"""Programs, parameters and O-word structure.

A :class:`Program` is one file's lexed lines plus the links between its O-word
statements, found once by a scan with a stack: every ``sub`` knows its
``endsub``, every loop head its end, every ``if`` its ``elseif``/``else``/``endif``
chain, every ``break``/``continue`` its loop.  The interpreter then runs the
program with a program counter and jumps along these links, so control flow
costs no re-reading of the file.

:class:`Params` holds numbered parameters (``#1`` .. ``#5601``), global named
parameters (``#<_name>``) and the local named parameters of the current call
frame.  Subroutine calls save ``#1`` .. ``#30`` and the local names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .expressions import ExprError
from .lexer import Line, lex_line

__all__ = ["Program", "Params", "StructureError", "build_program", "link_program",
           "last_nonempty", "N_PARAMS"]

N_PARAMS = 5602


@dataclass
class StructureError:
    """An O-word structure problem found by the scan (GC015)."""

    index: int  # line index (0-based)
    message: str


@dataclass
class Program:
    """One source file ready to run.

    Attributes
    ----------
    file : str
    lines : list of Line (index ``i`` is source line ``i + 1``), or a sequence that lexes
        them when looked up (:class:`~._lazy.LazyLines`, a streamed run's)
    subs : dict, subroutine name -> (index of ``sub``, index of ``endsub``)
    link : dict, line index -> index of the partner statement:
        ``sub``->``endsub``; ``while``->``endwhile`` and back; ``do``->its
        closing ``while`` and back; ``repeat``<->``endrepeat``; every branch of
        an ``if`` chain -> the next branch (``elseif``/``else``/``endif``);
        ``break`` -> loop end; ``continue`` -> loop test.
    endif : dict, branch index -> index of its ``endif``
    loop_head : dict, loop end index -> loop head index
    errors : list of StructureError
    """

    file: str
    lines: list
    subs: dict = field(default_factory=dict)
    link: dict = field(default_factory=dict)
    endif: dict = field(default_factory=dict)
    do_while: set = field(default_factory=set)  # indices of 'while' that close a 'do'
    errors: list = field(default_factory=list)


def build_program(text: str, file: str, max_line_length: int | None = None) -> Program:
    """Lex every line of ``text`` and link its O-word statements.

    Lines longer than ``max_line_length`` are not lexed (they stay empty; the
    caller reports them).
    """
    lim = max_line_length
    lines = [lex_line(t, i + 1) if lim is None or len(t) <= lim else Line(i + 1, t[:lim])
             for i, t in enumerate(text.split("\n"))]
    prog = Program(file, lines)
    link_program(prog)
    return prog


def last_nonempty(lines) -> int:
    """The number of the last line that is not empty (1 if none), looked up from the end."""
    for i in range(len(lines) - 1, -1, -1):
        if not lines[i].empty:
            return lines[i].number
    return 1


def _owords(lines):
    if hasattr(lines, "owords"):
        return lines.owords()
    return ((i, ln) for i, ln in enumerate(lines) if ln.oword is not None)


def link_program(prog: Program):
    """Link the O-word statements of ``prog.lines`` (``subs``, ``link``, ``endif``,
    ``do_while``, ``errors``)."""
    stack: list[list] = []  # [keyword, name, index, extra]
    labels: dict[str, int] = {}  # O-word label -> line index of the statement that opened it
    for idx, line in _owords(prog.lines):
        ow = line.oword
        kw, name = ow.keyword, ow.name
        top = stack[-1] if stack else None
        opens = kw in ("sub", "do", "repeat", "if") or (
            kw == "while" and not (top is not None and top[0] == "do" and top[1] == name))
        if opens:
            if name in labels:
                prog.errors.append(StructureError(idx, f"O-word label O{name} is already used on "
                                                       f"line {labels[name] + 1}"))
            else:
                labels[name] = idx
        if kw in ("sub", "do", "repeat"):
            if kw == "sub" and any(s[0] == "sub" for s in stack):
                prog.errors.append(StructureError(idx, "a subroutine definition cannot be nested"))
            stack.append([kw, name, idx, None])
        elif kw == "while":
            if top is not None and top[0] == "do" and top[1] == name:
                stack.pop()
                prog.link[top[2]] = idx
                prog.link[idx] = top[2]
                prog.do_while.add(idx)
            else:
                stack.append([kw, name, idx, None])
        elif kw == "if":
            stack.append([kw, name, idx, [idx], kw])  # (the chain's last branch keyword)
        elif kw in ("elseif", "else"):
            if top is None or top[0] != "if" or top[1] != name:
                prog.errors.append(StructureError(idx, f"O{name} {kw} without a matching O{name} if"))
                continue
            branches = top[3]
            if top[4] == "else":
                prog.errors.append(StructureError(idx, f"O{name} {kw} after O{name} else"))
                continue
            branches.append(idx)
            top[4] = kw
        elif kw in ("endsub", "endwhile", "endrepeat", "endif"):
            opener = {"endsub": "sub", "endwhile": "while", "endrepeat": "repeat", "endif": "if"}[kw]
            if top is None or top[0] != opener or top[1] != name:
                found = f"O{top[1]} {top[0]}" if top else "nothing open"
                prog.errors.append(StructureError(idx, f"O{name} {kw} does not close O{name} {opener} "
                                                       f"({found})"))
                continue
            stack.pop()
            if kw == "endif":
                chain = top[3] + [idx]
                for a, b in zip(chain, chain[1:]):
                    prog.link[a] = b
                for a in chain:
                    prog.endif[a] = idx
            else:
                prog.link[top[2]] = idx
                prog.link[idx] = top[2]
                if kw == "endsub":
                    if name not in prog.subs:  # a redefinition is an error; the first one stays
                        prog.subs[name] = (top[2], idx)
        elif kw in ("break", "continue"):
            for s in reversed(stack):
                if s[1] == name and s[0] in ("while", "do", "repeat"):
                    prog.link[idx] = s[2]  # resolved to end/test at run time via the head
                    break
            else:
                prog.errors.append(StructureError(idx, f"O{name} {kw} outside a loop O{name}"))
        # call, return: resolved at run time
    for s in stack:
        prog.errors.append(StructureError(s[2], f"O{s[1]} {s[0]} is never closed"))


class Params:
    """Parameter store: numbered, global named and frame-local named parameters.

    Reads of an unset named parameter raise :class:`ExprError` (as LinuxCNC);
    unset numbered parameters read 0.
    """

    def __init__(self):
        self.numbered = [0.0] * N_PARAMS
        self.globals: dict[str, float] = {}
        self.locals: dict[str, float] = {}
        self.computed = {}  # read-only named parameters: name -> callable()

    # -- the expression environment interface
    def get(self, n: int, col: int = 0) -> float:
        return self.numbered[n]

    def get_named(self, name: str, col: int = 0) -> float:
        if name in self.computed:
            return self.computed[name]()
        table = self.globals if name.startswith("_") else self.locals
        try:
            return table[name]
        except KeyError:
            raise ExprError(f"named parameter #<{name}> is not defined", col) from None

    def exists(self, name: str) -> bool:
        if name in self.computed:
            return True
        return name in (self.globals if name.startswith("_") else self.locals)

    # -- writes
    def set(self, n: int, value: float):
        self.numbered[n] = value

    def set_named(self, name: str, value: float, col: int = 0):
        if name in self.computed:
            raise ExprError(f"#<{name}> is read-only", col)
        (self.globals if name.startswith("_") else self.locals)[name] = value


def lex_text(text: str) -> list[Line]:
    """Lex text without linking (helper for tests)."""
    return [lex_line(t, i + 1) for i, t in enumerate(text.split("\n"))]
