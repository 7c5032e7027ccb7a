"""The general RS-274/NGC interpreter: blocks, modal state, motion.

Each block is processed in the steps grbl's ``gcode.c`` made classic:

1. **read**: evaluate the words (expressions see the parameters as they were
   before the line), group G and M codes by modal group (:mod:`.modal`);
2. **check**: unknown, unsupported, repeated and conflicting words;
3. **execute** on a *copy* of the modal state, in RS-274/NGC's order of
   execution (feed mode, F, S, T, M6, spindle, coolant, dwell, plane, units,
   tool length offset, coordinate system, path control, distance modes,
   retract mode, G10/G28/G30/G92/G53, motion, stops);
4. **commit** the state, segments, events and parameter writes together.

A block that fails any step is reported (a Diagnostic at file:line:column of
the offending word) and changes nothing; interpretation goes on with the next
line, so one run reports every problem of a file.

Internally every length is mm and positions are **machine coordinates** of
the controlled point: ``machine = program + g5x + g92 + tlo`` (``tlo``, the tool
length offset, along ``GcodeOptions.tool_direction``).  Program-unit words are
scaled by the block's unit factor once, when read.
"""

from __future__ import annotations


from ..diagnostics import Diagnostic, make
from .blocks import BlockError, read_block
from .control import Params, Program, last_nonempty
from .cycles import CycleError
from .expressions import ExprError, evaluate, param_number
from .motion import MotionMixin
from .state import State

__all__ = ["Interpreter"]


class _Frame:
    __slots__ = ("prog", "return_pc", "saved", "saved_locals", "call_line")

    def __init__(self, prog, return_pc, saved, saved_locals, call_line):
        self.prog, self.return_pc = prog, return_pc
        self.saved, self.saved_locals, self.call_line = saved, saved_locals, call_line


class Interpreter(MotionMixin):
    """Runs :class:`Program` objects into segment records, events and diagnostics."""

    def __init__(self, options, tools=None, load_sub=None):
        self.opts = options
        self.tools = tools or {}
        self.load_sub = load_sub  # callable(name) -> (Program | None, Diagnostic | None)
        self.params = Params()
        self.state = State()
        self.records: list[dict] = []
        self.events: list = []
        self.diags: list[Diagnostic] = []
        self._repeats: dict = {}  # (code, file, line, column, message) -> times found
        self.ended = False
        self.frames: list[_Frame] = []
        self.loop_count: dict = {}
        self.repeat_left: dict = {}
        self.blocks = 0
        self.main: Program | None = None
        self._install_computed()

    # -- diagnostics ---------------------------------------------------------
    def diag(self, code, message, prog, line, column=None, text=None):
        """Record a diagnostic; ``text`` defaults to the source line (stripped).

        The same problem at the same place (a block run again by a loop or a
        call) is recorded once and counted: see :meth:`diagnostics`.
        """
        key = (code, prog.file, line, column, message)
        if key in self._repeats:
            self._repeats[key] += 1
            return
        self._repeats[key] = 1
        if text is None and line is not None and 0 < line <= len(prog.lines):
            text = prog.lines[line - 1].text.strip() or None
        self.diags.append(make(code, message, file=prog.file, line=line, column=column, text=text))

    def diagnostics(self) -> list[Diagnostic]:
        """Every recorded diagnostic once, those found again saying how often."""
        out = []
        for d in self.diags:
            n = self._repeats.get((d.code, d.file, d.line, d.column, d.message), 1)
            out.append(d if n == 1 else d.with_(message=f"{d.message} (found {n} times: the block "
                                                        "ran again in a loop or call)"))
        return out

    def _install_computed(self):
        st = lambda: self.state  # noqa: E731
        c = self.params.computed
        c["_metric"] = lambda: 1.0 if st().k == 1.0 else 0.0
        c["_imperial"] = lambda: 0.0 if st().k == 1.0 else 1.0
        c["_absolute"] = lambda: 1.0 if st().distance == 900 else 0.0
        c["_incremental"] = lambda: 1.0 if st().distance == 910 else 0.0
        for i, a in enumerate("xyz"):
            c["_" + a] = (lambda i=i: self.program_position(st())[i] / st().k)
        for a in "abcuvw":  # axes orthopost does not have: always 0, read-only as in LinuxCNC
            c["_" + a] = lambda: 0.0
        b = lambda v: 1.0 if v else 0.0  # noqa: E731
        c["_motion_mode"] = lambda: float(st().motion)
        c["_plane"] = lambda: float(st().plane)
        c["_coord_system"] = lambda: float(530 + 10 * st().coord if st().coord <= 6
                                           else 590 + st().coord - 6)
        c["_inverse_time"] = lambda: b(st().feed_mode == 930)
        c["_units_per_minute"] = lambda: b(st().feed_mode == 940)
        c["_units_per_rev"] = lambda: 0.0
        c["_retract_r_plane"] = lambda: b(not st().retract_old_z)
        c["_retract_old_z"] = lambda: b(st().retract_old_z)
        c["_ijk_absolute_mode"] = lambda: b(st().ijk_abs)
        c["_spindle_on"] = lambda: b(st().spindle in (3, 4))
        c["_spindle_cw"] = lambda: b(st().spindle == 3)
        c["_flood"] = lambda: b(8 in st().coolant)
        c["_mist"] = lambda: b(7 in st().coolant)
        c["_feed"] = lambda: st().feed / st().k
        c["_rpm"] = lambda: st().speed
        c["_current_tool"] = lambda: float(st().tool)
        c["_selected_tool"] = lambda: float(st().selected_tool)
        c["_call_level"] = lambda: float(len(self.frames))

    # -- running -------------------------------------------------------------
    def run(self, prog: Program):
        """Interpret ``prog`` (the main program) to its end."""
        for _ in self.steps(prog, None):
            pass

    def take(self):
        """``(records, events)`` made since the last take (events indexed within them)."""
        records, events = self.records, self.events
        self.records, self.events = [], []
        return records, events

    def steps(self, prog: Program, every: int | None):
        """Interpret ``prog`` (the main program) to its end, a generator: it yields (None)
        after each block at whose end ``every`` or more segment records are held (never
        when ``every`` is None), so that the caller can :meth:`take` them."""
        self.main = prog
        for err in prog.errors:
            self.diag("GC015", err.message, prog, err.index + 1, prog.lines[err.index].oword.column)
        tape = None  # None: not decided; True: started with %; False: no tape marks
        cur = prog
        pc = 0
        limit = self.opts.max_blocks
        while not self.ended:
            if pc >= len(cur.lines):
                if self.frames:  # a sub file ran off its end without endsub
                    self.diag("GC015", "subroutine file ended without endsub", cur, len(cur.lines))
                    cur, pc = self._return(None)
                    continue
                last = last_nonempty(cur.lines)
                self.diag("GC022", "program ends without M2, M30 or a closing %", cur, last)
                break
            line = cur.lines[pc]
            self.blocks += 1
            if self.blocks > limit:
                self.diag("GC016", f"more than {limit} blocks executed: stopped", cur, line.number)
                break
            if line.percent and cur is prog and not self.frames:
                if tape is None:
                    tape = True
                    pc += 1
                    continue
                self._end(cur, pc)
                break
            if tape is None and not line.empty:
                tape = False
            if line.oword is not None and line.error is None:
                if line.block_delete and self.opts.block_delete:
                    pc += 1
                    continue
                cur, pc = self._oword(cur, pc, line)
                continue
            self.exec_line(cur, line)
            if self.ended:
                self._end(cur, pc)
                break
            pc += 1
            if every is not None and len(self.records) >= every:
                yield

    def _end(self, cur, pc):
        self.ended = True
        if self.frames:
            return
        for line in cur.lines[pc + 1:]:
            if not line.empty and not line.percent:
                self.diag("GC012", "lines after the program end are ignored", cur, line.number,
                          1)
                return

    # -- O-words ---------------------------------------------------------------
    def _eval_args(self, prog, line):
        try:
            return [evaluate(a, self.params) for a in line.oword.args]
        except ExprError as exc:
            self.diag("GC014", exc.message, prog, line.number, exc.column)
            return None

    def _oword(self, prog, pc, line):
        ow = line.oword
        kw = ow.keyword
        link = prog.link
        if kw in ("sub",):
            return prog, link.get(pc, pc) + 1
        if kw in ("endsub", "return"):
            if not self.frames:
                self.diag("GC015", f"O{ow.name} {kw} outside a subroutine call", prog, line.number,
                          ow.column)
                return prog, pc + 1
            args = self._eval_args(prog, line)
            return self._return(args[0] if args else None)
        if kw == "call":
            return self._call(prog, pc, line)
        if kw == "endif":
            return prog, pc + 1
        if kw in ("elseif", "else"):
            return prog, prog.endif.get(pc, pc) + 1
        if kw == "if":
            b = pc
            while True:
                k = prog.lines[b].oword.keyword
                if k in ("if", "elseif"):
                    args = self._eval_args(prog, prog.lines[b])
                    if args is None or args[0] != 0.0:
                        return prog, b + 1
                    if b not in link:
                        return prog, pc + 1  # unclosed if (reported): run on
                    b = link[b]
                else:  # else or endif
                    return prog, b + 1
        if kw == "do":
            return prog, pc + 1
        if kw == "while":
            args = self._eval_args(prog, line)
            true = args is not None and args[0] != 0.0
            if pc in prog.do_while:
                head = link[pc]
                if true and self._again(prog, head, line):
                    return prog, head + 1
                return self._exit(prog, head, pc + 1)
            if pc not in link:
                return prog, pc + 1
            if true:
                return prog, pc + 1
            return self._exit(prog, pc, link[pc] + 1)
        if kw == "endwhile":
            head = link.get(pc)
            if head is None:
                return prog, pc + 1
            if self._again(prog, head, line):
                return prog, head
            return prog, pc + 1
        if kw == "repeat":
            args = self._eval_args(prog, line)
            if pc not in link:
                return prog, pc + 1
            n = 0 if args is None else int(round(args[0]))
            if n <= 0:
                return prog, link[pc] + 1
            self.repeat_left[(id(prog), len(self.frames), pc)] = n
            return prog, pc + 1
        if kw == "endrepeat":
            head = link.get(pc)
            if head is None:
                return prog, pc + 1
            key = (id(prog), len(self.frames), head)
            left = self.repeat_left.get(key, 1) - 1
            if left > 0 and self._again(prog, head, line):
                self.repeat_left[key] = left
                return prog, head + 1
            self.repeat_left.pop(key, None)
            return prog, pc + 1
        if kw in ("break", "continue"):
            head = link.get(pc)
            if head is None:
                return prog, pc + 1
            end = link.get(head)
            if end is None:
                return prog, pc + 1
            if kw == "break":
                self.repeat_left.pop((id(prog), len(self.frames), head), None)
                return self._exit(prog, head, end + 1)
            hk = prog.lines[head].oword.keyword
            return prog, head if hk == "while" else end
        return prog, pc + 1  # pragma: no cover

    def _again(self, prog, head, line) -> bool:
        """Count one more iteration of the loop at ``head``; False when over the limit."""
        key = (id(prog), len(self.frames), head)
        n = self.loop_count.get(key, 0) + 1
        if n >= self.opts.max_loop_iterations:
            self.diag("GC016", f"loop stopped after {self.opts.max_loop_iterations} iterations",
                      prog, prog.lines[head].number, prog.lines[head].oword.column)
            self.loop_count.pop(key, None)
            return False
        self.loop_count[key] = n
        return True

    def _exit(self, prog, head, pc):
        self.loop_count.pop((id(prog), len(self.frames), head), None)
        return prog, pc

    def _call(self, prog, pc, line):
        ow = line.oword
        args = self._eval_args(prog, line)
        if args is None:
            return prog, pc + 1
        target = None
        for p in (prog, self.main):
            if ow.name in p.subs:
                target = p
                break
        if target is None:
            target, err = self.load_sub(ow.name) if self.load_sub else (None, None)
            if target is None:
                code, msg = err if err else ("GC015", f"subroutine O<{ow.name}> is not defined")
                self.diag(code, msg, prog, line.number, ow.column)
                return prog, pc + 1
            for e in target.errors:
                self.diag("GC015", e.message, target, e.index + 1)
            if ow.name not in target.subs:
                self.diag("GC015", f"file for O<{ow.name}> does not define O<{ow.name}> sub", prog,
                          line.number, ow.column)
                return prog, pc + 1
        if len(self.frames) >= self.opts.max_call_depth:
            self.diag("GC016", f"call depth above {self.opts.max_call_depth}", prog, line.number,
                      ow.column)
            return prog, pc + 1
        if len(args) > 30:
            self.diag("GC015", "more than 30 call arguments", prog, line.number, ow.column)
            return prog, pc + 1
        p = self.params
        saved = p.numbered[1:31]
        self.frames.append(_Frame(prog, pc + 1, saved, p.locals, line.number))
        p.locals = {}
        p.numbered[1:31] = [*args, *([0.0] * (30 - len(args)))]
        return target, target.subs[ow.name][0] + 1

    def _return(self, value):
        fr = self.frames.pop()
        depth = len(self.frames)
        for table in (self.loop_count, self.repeat_left):  # loops left by the return
            for key in [key for key in table if key[1] > depth]:
                del table[key]
        p = self.params
        p.numbered[1:31] = fr.saved
        p.locals = fr.saved_locals
        if value is not None:
            p.globals["_value"] = value
            p.globals["_value_returned"] = 1.0
        else:
            p.globals["_value_returned"] = 0.0
        return fr.prog, fr.return_pc

    # -- one block -----------------------------------------------------------
    def exec_line(self, prog: Program, line):
        """Read, check, execute and commit one non-O-word line."""
        if line.error is not None:
            e = line.error
            self.diag(e.code, e.message, prog, line.number, e.column, e.text)
            return
        if line.block_delete and self.opts.block_delete:
            return
        for text, col in line.comments:
            t = text.strip()
            if t[:4].lower() == "msg,":
                self.diag("GC021", t[4:].strip(), prog, line.number, col)
                self._event_now(line, "message", f"(MSG,{t[4:].strip()})", prog)
        if not line.words and not line.assignments:
            return
        try:
            values = [(w.letter, evaluate(w.value, self.params), w.column) for w in line.words]
            assigns = [(t, evaluate(v, self.params), c) for t, v, c in line.assignments]
            block = read_block(values, line.number)
        except ExprError as exc:
            self.diag("GC014", exc.message, prog, line.number, exc.column)
            return
        except BlockError as exc:
            self.diag(exc.code, exc.message, prog, line.number, exc.column, exc.text)
            return
        st = self.state.copy()
        self.pending_params: dict[int, float] = {}
        self.pending_named: dict[str, float] = {}
        self.new_records: list[dict] = []
        self.new_events: list = []
        self.cur_line = self._source_line(prog, line)
        try:
            for target, value, col in assigns:
                kind, key, _ = target
                if kind == "named":
                    if key in self.params.computed:
                        raise BlockError("GC014", f"#<{key}> is read-only", col)
                    self.pending_named[key] = value
                else:
                    self.pending_params[param_number(evaluate(key, self.params), col)] = value
            self.execute(st, block)
        except BlockError as exc:
            self.diag(exc.code, exc.message, prog, line.number, exc.column, exc.text)
            return
        except ExprError as exc:
            self.diag("GC014", exc.message, prog, line.number, exc.column)
            return
        except CycleError as exc:
            self.diag("GC020", exc.message, prog, line.number, exc.column or block.motion_col)
            return
        # commit
        self.state = st
        for n, v in self.pending_params.items():
            self.params.numbered[n] = v
        for k, v in self.pending_named.items():
            self.params.set_named(k, v)
        base = len(self.records)
        self.records.extend(self.new_records)
        for offset, ev in self.new_events:
            self.events.append(ev.__class__(base + offset, ev.line, ev.kind, ev.words))
        if st.ended:
            self.ended = True

    def _source_line(self, prog, line) -> int:
        """Line reported for segments: own line in the main file, else the outer call's."""
        if prog is self.main or not self.frames:
            return line.number
        for fr in self.frames:  # outermost frame whose caller is the main file
            if fr.prog is self.main:
                return fr.call_line
        return line.number  # pragma: no cover

    def _event_now(self, line, kind, words, prog):
        from .toolpath import Event
        self.events.append(Event(len(self.records), self._source_line(prog, line), kind, words))

    def param(self, n: int) -> float:
        """Parameter ``n`` as this block sees it (its own pending writes included)."""
        return self.pending_params.get(n, self.params.numbered[n])

    def set_param(self, n: int, value: float):
        self.pending_params[n] = value
