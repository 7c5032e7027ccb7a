"""Programs only the general interpreter reads: parameters, expressions, O-word subroutines
(defined before and after their calls), while / do / repeat loops, if / elseif / else,
break and continue, canned cycles, a message, problems inside loops (counted), a long line,
non-ASCII comments; in any length (``cells``), for the lazy reading's tests."""

from __future__ import annotations


def general_program(cells: int = 40, *, crlf: bool = False, bom: bool = False,
                    end: bool = True) -> str:
    """A pocket of ``cells`` cells, each cut by a subroutine call inside a while loop
    (about 30 segments and 25 lines a cell)."""
    out = [
        "%",
        "(pocket, r\u00e9glages: #-parameters and O-words)",
        "#<depth>=-1.5",
        "#<step>=[4.0/2]",
        "#1=1500",
        "G21 G90 G17 G94 G64 P0.01",
        "o<cell> sub",
        "  (cut one cell at #1,#2)",
        "  G0 X#1 Y#2",
        "  G1 Z#<_depth_here> F[#<_f>]",
        "  #3=0",
        "  o101 while [#3 LT 4]",
        "    G1 X[#1 + #3 * 0.5] Y[#2 + 1] F#<_f>",
        "    o102 if [#3 EQ 2]",
        "      G2 X[#1 + #3 * 0.5 + 1] Y[#2 + 1] I0.5 J0",
        "    o102 elseif [#3 EQ 3]",
        "      G1 Y[#2]",
        "    o102 else",
        "      G1 X[#1 + #3 * 0.5 + 0.5]",
        "    o102 endif",
        "    #3=[#3 + 1]",
        "  o101 endwhile",
        "  G1 X#1 Y#<nope> (a GC014 at every call: counted)",
        "  G0 Z2",
        "o<cell> endsub",
        "#<_f>=[#1 * 1.2]",
        "#<_depth_here>=#<depth>",
        "S10000 M3",
        "G0 Z5",
    ]
    for k in range(cells):
        x, y = -20 + (k % 10) * 4, -20 + (k // 10 % 10) * 4
        out.append(f"N{10 * k + 1} o<cell> call [{x}] [{y}]")
        out.append(f"o<later> call [{x + 1}] [{y}]")
        if k % 7 == 3:
            out.append(f"G1 X{x} Y{y} Z#<undefined> (a GC014 every time)")
        if k % 11 == 5:
            out.append(f"o{100000 + k} repeat [3]")
            out.append("  G91 G1 X0.2 F900")
            out.append("  G90")
            out.append(f"o{100000 + k} endrepeat")
        if k % 13 == 8:
            out.append(f"o{200000 + k} do")
            out.append("  #4=[#4 + 1]")
            out.append(f"  o{300000 + k} if [#4 GT 2]")
            out.append(f"    o{200000 + k} break")
            out.append(f"  o{300000 + k} endif")
            out.append("  G1 X[#4] Y1 F1000")
            out.append(f"o{200000 + k} while [1]")
            out.append("#4=0")
        if k == 2:
            out.append("(MSG, halfway \u00e0 peu pr\u00e8s)")
            out.append("G1 X1 Y1 F1000 (" + "x" * 300 + ")")  # GC010: over 252 characters
        if k == 4:
            out.append("G99 G81 X2 Y2 Z-1 R1 F500")
            out.append("G80")
    out += ["G0 Z10", "M5"]
    out += ["o<later> sub", "  G1 X#1 Y[#2 + 0.5] F700", "o<later> endsub"]
    if end:
        out += ["M30", "%"]
    nl = "\r\n" if crlf else "\n"
    return ("\ufeff" if bom else "") + nl.join(out) + nl
