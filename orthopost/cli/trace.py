"""``orthopost trace info | export | plot``: look into an MCAP trace without Foxglove."""

from __future__ import annotations

import csv
import io
import json
import math
import sys

import click

from ._options import EXIT_INPUT, verbosity_options, write_or_exit

#: worst values reported by ``info`` and marked by ``plot``:
#: (topic, fields, "max" | "min" | "absmax", label, limit: metadata key, a number, or None)
WORST = (
    ("/conditioning", ("kappa",), "max", "kappa", "kappa_max"),
    ("/conditioning", ("psi_1",), "min", "psi (smallest)", "psi_min"),
    ("/conditioning", ("psi_3",), "max", "psi (largest)", "psi_max"),
    ("/conditioning", ("alpha_1", "alpha_2", "alpha_3"), "absmax", "|alpha| deg", "alpha_max_deg"),
    ("/joints", ("v_util_1", "v_util_2", "v_util_3"), "max", "velocity utilisation", 1.0),
    ("/joints", ("a_util_1", "a_util_2", "a_util_3"), "max", "acceleration utilisation", 1.0),
    ("/joints", ("rho_1", "rho_2", "rho_3"), "min", "rho (lowest) mm", "stroke_min_mm"),
    ("/joints", ("rho_1", "rho_2", "rho_3"), "max", "rho (highest) mm", "stroke_max_mm"),
    ("/bars", ("stress_1", "stress_2", "stress_3"), "max", "bar stress MPa", "allowable_stress_mpa"),
    ("/bars", ("buckling_margin_1", "buckling_margin_2", "buckling_margin_3"), "min",
     "buckling margin", 1.0),
    ("/path", ("speed",), "max", "tool speed mm/s", None),
)


def _fail(exc, file) -> None:
    from ..diagnostics import make

    click.echo(make(exc.code, str(exc), file=file).format(), err=True)
    raise SystemExit(EXIT_INPUT) from None


def _limit(meta: dict, key, k: int):
    """The limit of field ``k`` (0-based actuator) from the trace's ``limits`` metadata."""
    if key is None or isinstance(key, float):
        return key
    raw = meta.get("limits", {}).get(key)
    if raw is None:
        return None
    val = json.loads(raw)
    return float(val[k]) if isinstance(val, list) else float(val)


def worst_values(path, info) -> list[dict]:
    """Worst value of each :data:`WORST` row present in the trace, with its time and source line."""
    import numpy as np

    from ..outputs._trace_read import columns, read_topic

    cache, out = {}, []
    for topic, fields, how, label, limit_key in WORST:
        if topic not in info.channels or info.channels[topic][2] == 0:
            continue
        if topic not in cache:
            cache[topic] = read_topic(path, topic)
        _, rows = cache[topic]
        cols = columns(rows, ("t", "line", "sample", *fields))
        best = None
        for k, name in enumerate(fields):
            v = cols[name]
            if not np.isfinite(v).any():
                continue
            score = np.abs(v) if how == "absmax" else (-v if how == "min" else v)
            i = int(np.nanargmax(score))
            lim = _limit(info.metadata, limit_key, k if len(fields) > 1 else 0)
            cand = {"quantity": label, "field": name,
                    "value": float(abs(v[i]) if how == "absmax" else v[i]),
                    "t": float(cols["t"][i]), "line": int(cols["line"][i]),
                    "sample": int(cols["sample"][i]), "limit": lim, "_score": float(score[i])}
            if best is None or cand["_score"] > best["_score"]:
                best = cand
        if best is None:
            continue
        lim, v = best.pop("limit"), best["value"]
        best.pop("_score")
        best["limit"] = lim
        if lim is None:
            best["status"] = ""
        elif how == "max":
            best["status"] = "VIOLATED" if v > lim else "ok"
        elif how == "min":
            best["status"] = "VIOLATED" if v < lim else "ok"
        else:
            best["status"] = "VIOLATED" if abs(v) > lim else "ok"
        out.append(best)
    return out


@click.group("trace")
def command():
    """Inspect MCAP traces written by "orthopost post --trace".

    \b
    Examples:
      orthopost trace info pocket.mcap
      orthopost trace export pocket.mcap --topic /conditioning -o conditioning.csv
      orthopost trace plot pocket.mcap -o pocket.png
    """


@command.command("info")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@verbosity_options
def info(file, as_json):
    """Topics, message counts, time range, worst values and their source lines."""
    from ..outputs._trace_read import TraceError, open_info

    try:
        ti = open_info(file)
        worst = worst_values(file, ti)
    except TraceError as exc:
        _fail(exc, file)
    meta = ti.metadata.get("orthopost", {})
    if as_json:
        click.echo(json.dumps({
            "file": file, "message_count": ti.message_count, "chunk_count": ti.chunk_count,
            "start_s": ti.start_ns / 1e9, "end_s": ti.end_ns / 1e9,
            "topics": {t: {"schema": c[0], "messages": c[2]} for t, c in ti.channels.items()},
            "worst": worst, "attachments": [{"name": a[0], "media_type": a[1], "bytes": a[2]}
                                            for a in ti.attachments],
            "metadata": ti.metadata}, indent=2))
        return
    click.echo(f"{file}: orthopost {meta.get('version', '?')} trace of {meta.get('program', '?')}"
               f" on machine {meta.get('machine_name', '?')}")
    click.echo(f"  time {ti.start_ns / 1e9:.6f} .. {ti.end_ns / 1e9:.6f} s, "
               f"{ti.message_count} messages in {ti.chunk_count} chunks")
    click.echo(f"  {'topic':<20} {'schema':<28} {'messages':>9}")
    for topic, (schema, _, n) in ti.channels.items():
        click.echo(f"  {topic:<20} {schema:<28} {n:>9}")
    if worst:
        click.echo("worst values:")
        for w in worst:
            lim = "" if w["limit"] is None else f"limit {w['limit']:.6g}"
            click.echo(f"  {w['quantity']:<26} {w['value']:>12.6g}  ({w['field']}) at t={w['t']:.4f} s "
                       f"line {w['line']} sample {w['sample']}  {lim} {w['status']}".rstrip())
    if ti.attachments:
        click.echo("attachments: " + ", ".join(f"{a[0]} ({a[1]}, {a[2]} B)" for a in ti.attachments))


@command.command("export")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--topic", "-t", required=True, help="Topic to export, e.g. /conditioning.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="CSV file to write ('-' for standard output).")
@verbosity_options
def export(file, topic, output):
    """Write one topic as CSV: log_time_ns, then the message's fields.

    Fields of orthopost's channels come in their schema's order; nested Foxglove
    messages are flattened with dotted names, arrays kept as JSON text; null is
    an empty cell.
    """
    from ..diagnostics import make
    from ..outputs._trace_read import TraceError, flatten, open_info, read_topic
    from ..outputs.atomic import atomic_write

    try:
        ti = open_info(file)
        if topic not in ti.channels:
            click.echo(make("IO006", f"{file}: no topic {topic!r}; topics: {', '.join(ti.channels)}"
                            ).format(), err=True)
            raise SystemExit(EXIT_INPUT) from None
        times, rows = read_topic(file, topic)
    except TraceError as exc:
        _fail(exc, file)
    spec = ti.channels[topic][1] or {}
    names = list(spec.get("properties", {})) if spec.get("title", "").startswith("orthopost.") else []
    flat = [flatten(r) for r in rows]
    for r in flat:
        for k in r:
            if k not in names:
                names.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["log_time_ns", *names])
    for t, r in zip(times.tolist(), flat):
        w.writerow([t, *("" if r.get(k) is None else _cell(r.get(k)) for k in names)])
    data = buf.getvalue().encode()
    if output == "-":
        sys.stdout.write(buf.getvalue())
        return
    write_or_exit(output, lambda p: atomic_write(p, data, inputs=[file]))


def _cell(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return v


@command.command("plot")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
@click.option("--dpi", type=click.IntRange(30, 600), default=100, show_default=True,
              help="Resolution (the figure is 14 x 10 inches).")
@verbosity_options
def plot(file, output, dpi):
    """Plot psi, kappa and actuator utilisation against time (violations marked), and the path.

    Needs matplotlib (``pip install 'orthopost[plot]'``).
    """
    from ..diagnostics import make
    from ..outputs._trace_read import TraceError, open_info, read_topic

    try:
        import matplotlib
    except ImportError:
        click.echo("orthopost: trace plot needs matplotlib: pip install 'orthopost[plot]'", err=True)
        raise SystemExit(EXIT_INPUT) from None
    matplotlib.use("Agg")
    try:
        ti = open_info(file)
        data = {t: read_topic(file, t) for t in ("/conditioning", "/joints", "/path", "/diagnostics")
                if t in ti.channels}
    except TraceError as exc:
        _fail(exc, file)
    if "/conditioning" not in data and "/joints" not in data:
        click.echo(make("IO006", f"{file}: the trace has neither /conditioning nor /joints to plot").format(),
                   err=True)
        raise SystemExit(EXIT_INPUT) from None
    from ..outputs._trace_plot import draw

    write_or_exit(output, lambda p: draw(p, ti, data, dpi=dpi, inputs=[file]))
