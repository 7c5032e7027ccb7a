"""Options of the G-code stage (:class:`GcodeOptions`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GcodeOptions"]


@dataclass(frozen=True)
class GcodeOptions:
    """How to read and interpret a program.  Every field has a default.

    Attributes
    ----------
    block_delete : bool
        True: lines starting with ``/`` are skipped (the operator's block-delete
        switch is on).  False (default, as rs274): they are executed.
    tool_table : str or None
        Path of a LinuxCNC ``.tbl`` tool table for ``G43 H`` / ``M6``.
    tool_table_units : {"mm", "inch"}
        Units of the tool table's offsets.
    search_path : tuple of str
        Folders searched for ``O<name> call`` subroutine files (``name.ngc``).
        Files are never looked up anywhere else.
    max_loop_iterations : int
        Iterations of one loop (while / do / repeat) before it is stopped (GC016).
    max_call_depth : int
        Nesting depth of subroutine calls before a call is refused (GC016).
    max_blocks : int
        Total blocks executed before the run is stopped (GC016), a guard
        against runaway control flow.
    tool_direction : (3,) tuple of float
        Unit vector, machine coordinates, along which the tool length offset
        applies (LinuxCNC: +Z).
    max_line_length : int
        Longest accepted line (characters, line end excluded); rs274 accepts 252.
    keep_text : bool
        Keep the program text in ``Toolpath.source.text`` (outputs attach it).
    max_file_bytes : int
        Largest program file read (bytes; IO007 beyond): 1 GiB, some 40 M
        lines of CAM output, so that ``/dev/zero`` or a wrong file cannot
        exhaust memory.
    """

    block_delete: bool = False
    tool_table: str | None = None
    tool_table_units: str = "mm"
    search_path: tuple[str, ...] = ()
    max_loop_iterations: int = 1_000_000
    max_call_depth: int = 64
    max_blocks: int = 50_000_000
    tool_direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    max_line_length: int = 252
    keep_text: bool = False
    max_file_bytes: int = 1 << 30
