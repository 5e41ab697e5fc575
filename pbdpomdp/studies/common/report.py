"""The study report: one ``report.md`` with the run's provenance, findings, tables and figures.

A report states what was run and what came out, so that a reader can redo it: a header with the
package version (:data:`pbdpomdp.__version__`), the seed and the provenance (:mod:`.provenance`: git
commit, library versions, CPU, numba target, platform), the study's configuration as a JSON
block, the thesis's findings (§4.6-§4.7) each with its verdict and p-value *as computed* (a finding
that does not reproduce is listed as "not reproduced", never dropped), then the study's own sections
(markdown) and its figures embedded by paths relative to the report.

Files are written atomically (:mod:`pbdpomdp._atomic`): the text goes to a unique temporary file in
the target directory, which is then renamed over the target (:func:`os.replace`), so a crash never
leaves a half-written report, and a symlink planted in the output folder is refused.
"""
from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import pbdpomdp
from pbdpomdp._atomic import write_bytes
from pbdpomdp.studies.common.provenance import collect, markdown_lines
from pbdpomdp.studies.common.stats import Finding

__all__ = ["write_report", "markdown_table", "write_bytes_atomic", "json_default", "FINDING_COLUMNS"]

logger = logging.getLogger(__name__)

#: Columns of the findings table, in order (a "study" column is prepended when findings span studies).
FINDING_COLUMNS = ("claim", "source", "verdict", "p", "detail")
_EMPTY_CELL = "—"


def write_bytes_atomic(path: str | os.PathLike, data: bytes, root: str | os.PathLike | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`pbdpomdp._atomic.write_bytes`: a unique temporary
    file in the same directory, then rename; symlinks refused, below ``root`` too).

    The parent directory is created if missing. Returns the path written.
    """
    return write_bytes(path, data, root=root)


def _cell(value: Any, spec: str | Callable[[Any], str] | None) -> str:
    """One table cell as markdown text (pipes escaped, newlines folded)."""
    if value is None:
        text = _EMPTY_CELL
    elif callable(spec):
        text = str(spec(value))
    elif spec is not None:
        try:
            text = format(value, spec)
        except (TypeError, ValueError) as error:
            raise ValueError(f"formats: cannot format {value!r} with {spec!r}: {error}") from None
    elif isinstance(value, (bool, np.bool_)):
        text = str(bool(value))
    elif isinstance(value, (float, np.floating)):
        text = f"{float(value):.4g}"
    else:
        text = str(value)
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\r", "").replace("\n", "<br>")


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str],
                   formats: Mapping[str, str | Callable[[Any], str]] | None = None) -> str:
    """A GitHub-flavoured markdown table of ``rows`` restricted to ``columns``.

    Parameters
    ----------
    rows : sequence of mappings
        One mapping per row; every row must hold every column (``None`` prints as an em dash).
    columns : sequence of str
        Column keys, in order; they are also the header.
    formats : mapping, optional
        Per column, a format spec (``".3f"``, ``".2g"``, ...) or a callable ``value -> str``. Without
        one, floats print with 4 significant digits and anything else with ``str``.

    Returns
    -------
    str
        The table, lines joined by ``\\n``, with a trailing newline. Pipes inside cells are escaped
        and newlines become ``<br>``.
    """
    columns = list(columns)
    if not columns or not all(isinstance(c, str) and c for c in columns):
        raise ValueError(f"columns must be a non-empty sequence of non-empty strings, got {columns!r}")
    if len(set(columns)) != len(columns):
        raise ValueError(f"columns must be distinct, got {columns!r}")
    formats = dict(formats or {})
    unknown = set(formats) - set(columns)
    if unknown:
        raise ValueError(f"formats names columns not in the table: {sorted(unknown)}")
    lines = ["| " + " | ".join(_cell(c, None) for c in columns) + " |",
             "|" + "|".join("---" for _ in columns) + "|"]
    for index, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise ValueError(f"rows[{index}] must be a mapping, got {type(row).__name__}")
        missing = [c for c in columns if c not in row]
        if missing:
            raise ValueError(f"rows[{index}] lacks the column(s) {missing}")
        lines.append("| " + " | ".join(_cell(row[c], formats.get(c)) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _format_p(p: float | None) -> str:
    if p is None or not math.isfinite(p):
        return _EMPTY_CELL
    return f"{p:.3g}"


def findings_markdown(findings: Sequence[Finding]) -> str:
    """The findings as a markdown table (claim | source | verdict | p | detail) and a tally line.

    A "study" column comes first when the findings belong to more than one study. Verdicts are printed
    exactly as the :class:`~pbdpomdp.studies.common.stats.Finding` holds them.
    """
    findings = list(findings)
    for index, finding in enumerate(findings):
        if not isinstance(finding, Finding):
            raise ValueError(f"findings[{index}] must be a Finding, got {type(finding).__name__}")
    if not findings:
        return "No finding of the thesis was tested in this run.\n"
    columns = list(FINDING_COLUMNS)
    if len({f.study for f in findings}) > 1:
        columns.insert(0, "study")
    rows = [{"study": f.study, "claim": f.claim, "source": f.source, "verdict": f.verdict,
             "p": f.p_value, "detail": f.detail} for f in findings]
    counts: dict[str, int] = {}
    for f in findings:
        counts[f.verdict] = counts.get(f.verdict, 0) + 1
    tally = ", ".join(f"{n} {verdict}" for verdict, n in counts.items())
    return (f"{len(findings)} finding(s): {tally}.\n\n"
            + markdown_table(rows, columns, {"p": _format_p}))


def json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _figure_link(caption: str, figure: str | os.PathLike, out_dir: Path, index: int) -> str:
    if not isinstance(caption, str):
        raise ValueError(f"figures[{index}] caption must be a string, got {type(caption).__name__}")
    figure_path = Path(figure).resolve()
    if not figure_path.is_file():
        raise FileNotFoundError(f"figures[{index}]: no figure file {figure_path}")
    relative = Path(os.path.relpath(figure_path, out_dir.resolve())).as_posix()
    if relative.startswith("../"):
        logger.warning("figure %s lies outside the report directory %s", figure_path, out_dir)
    alt = caption.replace("[", "(").replace("]", ")").replace("\n", " ")
    target = relative.replace(" ", "%20").replace("(", "%28").replace(")", "%29")
    return f"![{alt}]({target})\n\n*{caption}*\n" if caption else f"![]({target})\n"


def write_report(out_dir: str | os.PathLike, title: str, sections: Sequence[tuple[str, str]],
                 figures: Sequence[tuple[str, str | os.PathLike]], config: Mapping[str, Any], seed: int,
                 findings: Sequence[Finding] | None = None, *,
                 metadata: Mapping[str, Any] | None = None, filename: str = "report.md",
                 provenance: Mapping[str, Any] | None = None) -> Path:
    """Write ``out_dir/report.md`` atomically and return its path.

    Parameters
    ----------
    out_dir : path
        Directory of the report (created if missing). Figure links are made relative to it.
    title : str
        The report's title (first-level heading).
    sections : sequence of (heading, markdown)
        The study's own sections, in order, each under a second-level heading.
    figures : sequence of (caption, path)
        PNG files to embed, in order; a relative path is taken relative to the current directory
        (as any path is), then linked relative to ``out_dir``. A missing file is a FileNotFoundError.
    config : mapping
        The study's configuration (``Config.to_json()``), printed as a JSON code block; numpy scalars
        and arrays are converted, anything else that JSON cannot hold is a ValueError.
    seed : int
        The run's root seed (non-negative).
    findings : sequence of Finding, optional
        The thesis's findings with their verdicts, as a table (claim | source | verdict | p | detail;
        a leading "study" column when they span studies). ``None`` leaves the section out; an empty
        list says that no finding was tested.
    metadata : mapping, optional
        Extra provenance lines for the header (e.g. ``{"workers": 2, "elapsed [s]": 81.3}``).
    filename : str
        Name of the report file inside ``out_dir``.
    provenance : mapping, optional
        Where the numbers were computed (:func:`~pbdpomdp.studies.common.provenance.collect`: commit,
        libraries, CPU, numba target, platform; with any note on results resumed under other
        provenance); default: this process's.

    Returns
    -------
    Path
        The report written.
    """
    if not isinstance(title, str) or not title.strip():
        raise ValueError(f"title must be a non-empty string, got {title!r}")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not isinstance(config, Mapping):
        raise ValueError(f"config must be a mapping (Config.to_json()), got {type(config).__name__}")
    if not isinstance(filename, str) or not filename or Path(filename).name != filename:
        raise ValueError(f"filename must be a bare file name, got {filename!r}")
    try:
        config_json = json.dumps(dict(config), indent=2, default=json_default, allow_nan=True)
    except (TypeError, ValueError) as error:
        raise ValueError(f"config is not JSON-serialisable: {error}") from None
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"out_dir {out_dir} exists and is not a directory")

    parts = [f"# {title.strip()}\n",
             f"- package: pbdpomdp {pbdpomdp.__version__}\n- seed: {int(seed)}\n"]
    for key, value in (metadata or {}).items():
        parts[-1] += f"- {key}: {value}\n"
    parts[-1] += markdown_lines(provenance if provenance is not None else collect())
    parts.append(f"## Configuration\n\n```json\n{config_json}\n```\n")
    if findings is not None:
        parts.append("## Findings of the thesis\n\n" + findings_markdown(findings))
    for index, section in enumerate(sections):
        if not (isinstance(section, tuple) and len(section) == 2
                and all(isinstance(s, str) for s in section)):
            raise ValueError(f"sections[{index}] must be a (heading, markdown) pair of strings")
        heading, body = section
        parts.append(f"## {heading.strip()}\n\n{body.strip()}\n")
    if figures:
        links = []
        for index, item in enumerate(figures):
            if not (isinstance(item, tuple) and len(item) == 2):
                raise ValueError(f"figures[{index}] must be a (caption, path) pair")
            links.append(_figure_link(item[0], item[1], out_dir, index))
        parts.append("## Figures\n\n" + "\n".join(links))
    text = "\n".join(parts)
    return write_bytes_atomic(out_dir / filename, text.encode("utf-8"), root=out_dir)
