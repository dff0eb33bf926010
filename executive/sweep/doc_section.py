"""A sweep's summary written into a markdown document: ``earthcut sweep SWEEP.yaml --into docs/results.md``.

The document keeps one block per sweep between two marker comments that name the sweep; the
block is replaced whole each time the sweep writes its results (a finished sweep's results are
remade with ``--resume`` without running anything), so the tables in docs/results.md are the
benchmark sweeps' own and never edited by hand. A document without the sweep's block gets it at
its end. The block is ``summary.md`` with its headings moved under the document's and without
the plots (their files stay in the sweep's folder).
"""

from __future__ import annotations

import re
from pathlib import Path

BEGIN = "<!-- begin earthcut sweep {name}: made by `earthcut sweep {file} --into`; edit the sweep, not this block -->"
END = "<!-- end earthcut sweep {name} -->"
_IMAGE = re.compile(r"^!\[[^\]]*\]\([^)]*\)\s*$")


def block_markdown(summary: str, command: str, level: int = 4) -> str:
    """``summary`` (summary.md's text) as a document's block: its ``#`` headings at ``level`` and below, the
    plots left out, the command that makes it first."""
    lines = [f"`{command}`", ""]
    for line in summary.splitlines():
        if _IMAGE.match(line):
            continue
        heading = re.match(r"^(#+) (.*)$", line)
        lines.append(f"{'#' * (len(heading.group(1)) + level - 1)} {heading.group(2)}" if heading else line)
    text = "\n".join(lines)
    return re.sub(r"\n{3,}", "\n\n", text).strip() + "\n"


def write_into(document: Path, name: str, file: str, block: str) -> None:
    """Replace sweep ``name``'s block in ``document`` by ``block`` (appended when it has none)."""
    begin, end = BEGIN.format(name=name, file=file), END.format(name=name)
    text = document.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(f"<!-- begin earthcut sweep {name}:") + r"[^\n]*\n.*?" + re.escape(end) + r"\n?",
                         re.S)
    new = f"{begin}\n\n{block}\n{end}\n"
    if pattern.search(text):
        text = pattern.sub(lambda _: new, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + new
    tmp = document.with_name(f".{document.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(document)


__all__ = ["BEGIN", "END", "block_markdown", "write_into"]
