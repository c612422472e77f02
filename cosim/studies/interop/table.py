"""The printed table of the checks: importer, what was run (wrapped), max deviation, tolerance,
result, time; the first line of a check's note follows what was run, in brackets."""
from __future__ import annotations

from .importer_checks import Check

WHAT_WIDTH = 96  # [characters] the widest "what was run" cell before it wraps
HEADER = ("importer", "what was run", "max deviation", "tolerance", "result", "time")


def _wrap(text: str, width: int) -> list[str]:
    """``text`` cut at spaces into lines of at most ``width`` (a word longer than that is cut)."""
    lines = []
    while len(text) > width:
        cut = text.rfind(" ", 0, width)
        cut = cut if cut > 0 else width
        lines.append(text[:cut])
        text = text[cut:].lstrip()
    return lines + [text]


def _line(cells, widths: list[int]) -> str:
    return "  ".join(cell.ljust(w) for cell, w in zip(cells, widths, strict=True))


def format_table(checks: list[Check]) -> str:
    rows = [(c.importer, c.what + (f" [{c.note.splitlines()[0]}]" if c.note else ""),
             "-" if c.deviation is None else f"{c.deviation:.3g}", f"{c.tolerance:.0e}", c.status,
             f"{c.seconds:.1f} s") for c in checks]
    widths = [max(len(r[i]) for r in [HEADER, *rows]) for i in range(len(HEADER))]
    widths[1] = min(widths[1], WHAT_WIDTH)

    out = [_line(HEADER, widths), _line(["-" * w for w in widths], widths)]
    for importer, what, *rest in rows:
        first, *more = _wrap(what, widths[1])
        out.append(_line([importer, first, *rest], widths))
        out += [_line(["", cell, "", "", "", ""], widths) for cell in more]
    return "\n".join(out)
