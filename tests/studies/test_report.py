"""Tests of pbdpomdp.studies.common.report: the report's provenance, config, findings (every verdict shown),
sections and relative figure links; markdown tables; atomic writes; bad input."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import pbdpomdp
from pbdpomdp.studies.common.report import markdown_table, write_bytes_atomic, write_report
from pbdpomdp.studies.common.stats import Finding

PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 32


@pytest.fixture
def findings() -> list[Finding]:
    return [
        Finding("exp1", "Q-EM travels less than GMM (Center)", "§4.6.2, Fig. 4.15a", "reproduced", 0.0012,
                "median Q-EM 0.51 m vs GMM 0.73 m"),
        Finding("exp1", "Q-EM travels less than Greedy | Right", "§4.6.2", "not reproduced", 0.62,
                "median Q-EM 0.80 m vs Greedy 0.71 m"),
        Finding("exp1", "policies beat the teachers", "§4.6.2, Fig. 4.16", "not tested", None, "no teachers run"),
    ]


def _sections(text: str) -> list[str]:
    return re.findall(r"^## (.+)$", text, flags=re.M)


def test_report_contents(tmp_path, findings):
    out = tmp_path / "run"
    figure = out / "figures" / "exp1 box.png"
    figure.parent.mkdir(parents=True)
    figure.write_bytes(PNG)
    config = {"runs": np.int64(25), "conditions": ["Center", "Left", "Right"], "speed": np.float32(0.01),
              "start": np.array([0.45, 0.0, 0.12])}
    report = write_report(out, "Experiment 1", [("Distances", "| a | b |\n|---|---|\n| 1 | 2 |")],
                          [("Fig. 4.15a: distances [m]", figure)], config, seed=1234, findings=findings,
                          metadata={"workers": 2})
    assert report == out / "report.md"
    text = report.read_text(encoding="utf-8")
    assert text.startswith("# Experiment 1\n")
    assert f"pbdpomdp {pbdpomdp.__version__}" in text
    assert "- seed: 1234" in text and "- workers: 2" in text
    assert _sections(text) == ["Configuration", "Findings of the thesis", "Distances", "Figures"]
    block = re.search(r"```json\n(.*?)\n```", text, flags=re.S).group(1)
    assert json.loads(block) == {"runs": 25, "conditions": ["Center", "Left", "Right"],
                                 "speed": pytest.approx(0.01), "start": [0.45, 0.0, 0.12]}
    # Every verdict is shown as is, with its p-value; a pipe inside a claim is escaped.
    rows = [line for line in text.splitlines() if line.startswith("| ") and "§4.6" in line]
    assert len(rows) == 3
    assert "| reproduced | 0.0012 |" in rows[0]
    assert "| not reproduced | 0.62 |" in rows[1] and "Greedy \\| Right" in rows[1]
    assert "| not tested | — |" in rows[2]
    assert "3 finding(s): 1 reproduced, 1 not reproduced, 1 not tested." in text
    assert "| claim | source | verdict | p | detail |" in text  # one study: no study column
    # The figure is embedded by a path relative to the report.
    link = re.search(r"!\[Fig. 4.15a: distances \(m\)\]\((.+?)\)", text).group(1)
    assert link == "figures/exp1%20box.png"
    assert (out / link.replace("%20", " ")).read_bytes() == PNG
    assert sorted(p.name for p in out.iterdir()) == ["figures", "report.md"]  # no temporary file left


def test_report_study_column_and_empty_findings(tmp_path, findings):
    other = Finding("exp3", "policies beat the teachers", "§4.6.2", "partly", 0.08, "right direction")
    text = write_report(tmp_path, "All", [], [], {}, 0, findings + [other]).read_text()
    assert "| study | claim | source | verdict | p | detail |" in text
    assert "| exp3 | policies beat the teachers | §4.6.2 | partly | 0.08 |" in text
    text = write_report(tmp_path, "None tested", [], [], {}, 0, []).read_text()
    assert "No finding of the thesis was tested" in text
    text = write_report(tmp_path, "No findings section", [], [], {}, 0, None).read_text()
    assert "Findings" not in text and "Figures" not in text


def test_report_relative_paths_resolve_from_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("results").mkdir()
    Path("results/box.png").write_bytes(PNG)
    Path("elsewhere.png").write_bytes(PNG)
    text = write_report("results", "t", [], [("in", "results/box.png"), ("out", Path("elsewhere.png"))],
                        {}, 1).read_text()
    assert "](box.png)" in text and "](../elsewhere.png)" in text


def test_report_is_atomic_and_replaces(tmp_path):
    first = write_report(tmp_path, "first", [], [], {}, 1)
    second = write_report(tmp_path, "second", [], [], {}, 1)
    assert first == second and second.read_text().startswith("# second")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_write_bytes_atomic_leaves_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "a.bin"
    write_bytes_atomic(target, b"old")

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_bytes_atomic(target, b"new")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]


@pytest.mark.parametrize("kwargs, error, match", [
    ({"title": " "}, ValueError, "title"),
    ({"seed": -1}, ValueError, "seed"),
    ({"seed": 1.5}, ValueError, "seed"),
    ({"config": [1, 2]}, ValueError, "config"),
    ({"config": {"f": object()}}, ValueError, "config is not JSON"),
    ({"sections": [("only heading",)]}, ValueError, "sections\\[0\\]"),
    ({"figures": [("missing", "nope.png")]}, FileNotFoundError, "figures\\[0\\]"),
    ({"findings": ["reproduced"]}, ValueError, "findings\\[0\\]"),
    ({"filename": "../report.md"}, ValueError, "filename"),
])
def test_report_bad_input(tmp_path, kwargs, error, match):
    arguments = {"out_dir": tmp_path / "r", "title": "t", "sections": [], "figures": [], "config": {}, "seed": 0}
    arguments.update(kwargs)
    with pytest.raises(error, match=match):
        write_report(**arguments)
    assert not (tmp_path / "r" / "report.md").exists()


def test_report_out_dir_is_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="out_dir"):
        write_report(tmp_path / "file", "t", [], [], {}, 0)


def test_markdown_table_formats_and_escapes():
    rows = [{"policy": "GMM", "median": 0.73456, "n": 25, "p": None, "note": "a|b\nc", "ok": True},
            {"policy": "Q-EM", "median": 0.5, "n": 25, "p": 1.23e-5, "note": "", "ok": False}]
    table = markdown_table(rows, ["policy", "median", "n", "p", "note", "ok"], {"median": ".2f", "p": lambda v: f"{v:.1e}"})
    lines = table.splitlines()
    assert lines[0] == "| policy | median | n | p | note | ok |"
    assert lines[1] == "|---|---|---|---|---|---|"
    assert lines[2] == "| GMM | 0.73 | 25 | — | a\\|b<br>c | True |"
    assert lines[3] == "| Q-EM | 0.50 | 25 | 1.2e-05 |  | False |"
    assert table.endswith("\n") and len(lines) == 4
    assert markdown_table([{"x": 1.0 / 3}], ["x"]) == "| x |\n|---|\n| 0.3333 |\n"
    assert markdown_table([], ["x"]) == "| x |\n|---|\n"


@pytest.mark.parametrize("rows, columns, formats, match", [
    ([{"a": 1}], [], None, "columns"),
    ([{"a": 1}], ["a", "a"], None, "distinct"),
    ([{"a": 1}], ["a", "b"], None, "rows\\[0\\] lacks"),
    ([1], ["a"], None, "rows\\[0\\] must be a mapping"),
    ([{"a": 1}], ["a"], {"b": ".2f"}, "formats"),
    ([{"a": "text"}], ["a"], {"a": ".2f"}, "formats"),
])
def test_markdown_table_bad_input(rows, columns, formats, match):
    with pytest.raises(ValueError, match=match):
        markdown_table(rows, columns, formats)
