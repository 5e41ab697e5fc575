"""A study's findings over independent replicates (seeds S, S+1, ..., S+N−1): does a verdict survive
another seed?

Each replicate is the whole study at its own seed — the teachers' protocol, the learning and every
rollout seeded from it — written in its own folder ``OUT/seed-<s>/`` exactly as ``study NAME --seed s
--out OUT/seed-<s>`` writes it. :func:`aggregate` is a pure function of the replicates' findings
(matched by study and claim); for each finding it gives

* each replicate's verdict, p-value and effect (``None`` where the replicate did not test it);
* ``reproduced``: in how many of the N replicates the verdict was "reproduced" ("k of N");
* ``combined_p``: **Stouffer's** combination of the replicates' one-sided p-values,
  Z = Σ_r Φ⁻¹(1 − p_r) / √n, p = 1 − Φ(Z) (:func:`combine_one_sided`, = ``scipy.stats.combine_pvalues(
  p, method="stouffer")``). The replicates are independent (disjoint seeds for every random draw) and
  each p is the study's own one-sided test of the claim's direction (Gehan's test of the censored
  distances, or Mann-Whitney's), so under the null of no effect in any replicate the Z_r are
  independent standard normals. Stouffer rather than Fisher because the question is whether the
  evidence *as a whole* points the claimed way: Fisher's −2 Σ log p_r is carried by the smallest p
  alone (one replicate at p = 1e-6 makes it significant while four others point the other way at
  p = 0.9), whereas in Stouffer's sum a replicate contradicting the claim (p near 1, Z_r < 0) counts
  against it as much as a supporting one counts for it — a verdict that flips with the seed is not a
  finding. Equal weights: every replicate has the same run counts. Each p is clipped to [1e-15,
  1 − 1e-15] first (|Z_r| ≤ 7.9), so that a p of exactly 0 or 1 (a test's underflow) cannot make the
  sum infinite or undefined. Findings without a one-sided p (two-sided or variance tests, claims of no
  difference, verdicts without a test) get only "k of N";
* ``effect``: the replicates' effects (for "A travels less than B", median(A) − median(B), m) with
  their median, min and max.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from pbdpomdp import __version__
from pbdpomdp._atomic import write_text
from pbdpomdp.studies.common import provenance as provenance_
from pbdpomdp.studies.common.report import json_default, markdown_table, write_report
from pbdpomdp.studies.common.stats import Finding

__all__ = ["Replicate", "Aggregate", "replicate_seeds", "replicate_folder", "combine_one_sided", "aggregate",
           "aggregate_markdown", "load_replicate", "write_aggregate", "COMBINATION", "RESULT_FILES"]

#: How the replicates' p-values are combined (see the module docstring).
COMBINATION = "Stouffer's Z of the replicates' one-sided p-values (equal weights)"
#: A study's results file in its folder: results.json, or toy2d's summary.json.
RESULT_FILES = ("results.json", "summary.json")
_CLIP = 1e-15
_SHORT = {"reproduced": "yes", "not reproduced": "no", "partly": "partly", "not tested": "untested"}


def replicate_seeds(seed: int, n: int) -> list[int]:
    """The seeds of ``n`` replicates from root seed ``seed``: seed, seed + 1, ..., seed + n − 1."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"--seeds must be a positive integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {seed!r}")
    return [seed + r for r in range(n)]


def replicate_folder(out: Path, seed: int) -> Path:
    """Where the replicate of seed ``seed`` is written: ``out/seed-<seed>``."""
    return Path(out) / f"seed-{int(seed)}"


@dataclass(frozen=True)
class Replicate:
    """One replicate: its seed, its findings and where and under what it was computed."""

    seed: int
    findings: tuple[Finding, ...]
    folder: str | None = None
    provenance: dict | None = None
    #: Notes on results read back that were written under other provenance (one line each).
    resumed_from: tuple[str, ...] = ()
    #: The replicate's distance table rows (results.json ``distances``), if it has one.
    distances: tuple[dict, ...] = ()


@dataclass(frozen=True)
class Aggregate:
    """One finding over N replicates (see the module docstring). Per-replicate tuples are in seed
    order, ``None`` where that replicate did not test the finding."""

    study: str
    claim: str
    source: str
    seeds: tuple[int, ...]
    verdicts: tuple[str | None, ...]
    p_values: tuple[float | None, ...]
    effects: tuple[float | None, ...]
    one_sided: bool
    details: tuple[str | None, ...] = field(default=(), compare=False)

    @property
    def n(self) -> int:
        """The number of replicates."""
        return len(self.seeds)

    @property
    def tested(self) -> int:
        """Replicates that tested the finding (a verdict other than "not tested")."""
        return sum(v not in (None, "not tested") for v in self.verdicts)

    @property
    def reproduced(self) -> int:
        """Replicates whose verdict is "reproduced"."""
        return sum(v == "reproduced" for v in self.verdicts)

    @property
    def combined_p(self) -> float | None:
        """Stouffer's combined one-sided p (None without a one-sided p in every tested replicate)."""
        ps = [p for p, v in zip(self.p_values, self.verdicts) if v not in (None, "not tested")]
        if not self.one_sided or not ps or any(p is None for p in ps):
            return None
        return combine_one_sided(ps)

    @property
    def effect(self) -> dict | None:
        """{"median", "min", "max"} of the replicates' effects (None when no replicate has one)."""
        values = [e for e in self.effects if e is not None and math.isfinite(e)]
        if not values:
            return None
        return {"median": float(np.median(values)), "min": float(min(values)), "max": float(max(values))}

    def to_json(self) -> dict:
        return {"study": self.study, "claim": self.claim, "source": self.source, "n": self.n,
                "tested": self.tested, "reproduced": self.reproduced, "combined_p": self.combined_p,
                "combination": COMBINATION if self.combined_p is not None else None,
                "effect": self.effect,
                "replicates": [{"seed": s, "verdict": v, "p_value": p, "effect": e, "detail": d}
                               for s, v, p, e, d in zip(self.seeds, self.verdicts, self.p_values, self.effects,
                                                        self.details or (None,) * self.n)]}


def combine_one_sided(p_values: Sequence[float]) -> float:
    """Stouffer's combined p of independent one-sided p-values (module docstring: why, and the clip)."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or p.size == 0 or not np.all((p >= 0) & (p <= 1)):
        raise ValueError(f"p-values must be a non-empty list of numbers in [0, 1], got {p_values!r}")
    z = stats.norm.isf(np.clip(p, _CLIP, 1 - _CLIP))
    return float(stats.norm.sf(z.sum() / np.sqrt(p.size)))


def aggregate(replicates: Sequence[Replicate]) -> list[Aggregate]:
    """Every finding of ``replicates`` (matched by study and claim, in order of first appearance) over
    the replicates, in their seed order. A finding is one-sided when every replicate that tested it
    gave a one-sided p."""
    replicates = sorted(replicates, key=lambda r: r.seed)
    if len({r.seed for r in replicates}) != len(replicates):
        raise ValueError("replicates must have distinct seeds")
    order: dict[tuple[str, str], str] = {}
    by_seed: list[dict[tuple[str, str], Finding]] = []
    for replicate in replicates:
        found = {}
        for finding in replicate.findings:
            key = (finding.study, finding.claim)
            if key in found:
                raise ValueError(f"seed {replicate.seed}: finding {finding.claim!r} appears twice")
            found[key] = finding
            order.setdefault(key, finding.source)
        by_seed.append(found)
    out = []
    for key, source in order.items():
        got = [found.get(key) for found in by_seed]
        tested = [f for f in got if f is not None and f.verdict != "not tested"]
        out.append(Aggregate(
            study=key[0], claim=key[1], source=source, seeds=tuple(r.seed for r in replicates),
            verdicts=tuple(None if f is None else f.verdict for f in got),
            p_values=tuple(None if f is None else f.p_value for f in got),
            effects=tuple(None if f is None else f.effect for f in got),
            one_sided=bool(tested) and all(f.one_sided for f in tested),
            details=tuple(None if f is None else f.detail for f in got)))
    return out


def _p(value: float | None) -> str:
    if value is None:
        return "—"
    return "< 1e-4" if value < 1e-4 else f"{value:.2g}"


def aggregate_markdown(aggregates: Sequence[Aggregate]) -> str:
    """The findings table: claim | source | "reproduced in k of N seeds" | combined p | effect | each
    seed's verdict and p (a "study" column first when the findings span studies)."""
    if not aggregates:
        return "No finding of the thesis was tested in these replicates.\n"
    seeds = aggregates[0].seeds
    rows = []
    for a in aggregates:
        effect = a.effect
        rows.append({
            "study": a.study, "claim": a.claim, "source": a.source,
            "reproduced": f"{a.reproduced} of {a.n} seeds" + (f" (tested in {a.tested})" if a.tested < a.n else ""),
            "combined p": _p(a.combined_p),
            "effect": "—" if effect is None else
            f"{effect['median']:+.3f} ({effect['min']:+.3f}..{effect['max']:+.3f})",
            "per seed": ", ".join(f"{s}: " + ("—" if v is None else _SHORT[v] + ("" if p is None else f" {_p(p)}"))
                                  for s, v, p in zip(a.seeds, a.verdicts, a.p_values))})
    columns = ["claim", "source", "reproduced", "combined p", "effect", "per seed"]
    if len({a.study for a in aggregates}) > 1:
        columns.insert(0, "study")
    return (f"{len(aggregates)} finding(s) over {len(seeds)} seeds ({seeds[0]}..{seeds[-1]}). *reproduced*: "
            "in how many seeds the study's verdict was \"reproduced\"; *combined p*: "
            f"{COMBINATION} (one-sided tests only); *effect*: median difference of the claim's two "
            "samples (A − B for \"A travels less than B\", m in the search studies; medians of censored "
            "distances are lower bounds), the median over the seeds and their min..max.\n\n"
            + markdown_table(rows, columns, {}))


def _results_file(folder: Path) -> Path | None:
    return next((folder / name for name in RESULT_FILES if (folder / name).is_file()), None)


def load_replicate(folder: Path, seed: int, config: Mapping[str, Any],
                   current: Mapping[str, Any] | None = None) -> Replicate | None:
    """The finished replicate in ``folder`` (its report.md and results file written), or None when
    it is not finished (to be run, resuming from its store).

    Raises
    ------
    ValueError
        The folder holds a finished replicate of another package version or config.
    """
    folder = Path(folder)
    path = _results_file(folder)
    if not (folder / "report.md").is_file() or path is None:
        return None
    try:
        data = json.loads(path.read_text())
        findings = tuple(Finding.from_json(f) for f in data["findings"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path} cannot be read back ({error}); remove {folder} to rerun that seed") from None
    wanted = json.loads(json.dumps(dict(config), default=json_default))
    version = data.get("version", (data.get("provenance") or {}).get("package"))
    if version != __version__ or data.get("config") != wanted:
        raise ValueError(f"{folder} holds seed {seed} of another pbdpomdp version or config; use another --out "
                         f"or remove {folder}")
    written = data.get("provenance")
    notes = list((written or {}).get("resumed_from") or ())
    changed = provenance_.differences(written, current or provenance_.collect())
    if changed:
        notes.append(f"seed {seed} read back from results written under other provenance: "
                     f"{provenance_.describe(changed)}")
    return Replicate(seed, findings, folder.name, written, tuple(notes), tuple(data.get("distances") or ()))


def write_aggregate(out_dir: Path, title: str, study: str, replicates: Sequence[Replicate],
                    config: Mapping[str, Any], provenance: Mapping[str, Any] | None = None) -> list[Path]:
    """Write ``out_dir/results.json`` and ``out_dir/report.md``: the aggregated findings of
    ``replicates``, each replicate's folder and provenance, and this run's provenance (with every
    replicate's note on results resumed under other provenance)."""
    out_dir = Path(out_dir)
    replicates = sorted(replicates, key=lambda r: r.seed)
    aggregates = aggregate(replicates)
    notes = [note for r in replicates for note in r.resumed_from]
    provenance = dict(provenance or provenance_.collect())
    provenance["resumed_from"] = list(dict.fromkeys([*(provenance.get("resumed_from") or ()), *notes]))
    seeds = [r.seed for r in replicates]
    data = {"study": study, "version": __version__, "config": {**dict(config), "seed": None}, "seeds": seeds,
            "combination": COMBINATION, "findings": [a.to_json() for a in aggregates],
            "replicates": [{"seed": r.seed, "folder": r.folder, "provenance": r.provenance,
                            "resumed_from": list(r.resumed_from)} for r in replicates],
            "distances": [{"seed": r.seed, **row} for r in replicates for row in r.distances],
            "provenance": provenance}
    make = write_text(out_dir / "results.json", json.dumps(data, indent=1, default=json_default), root=out_dir)
    rows = [{"seed": r.seed, "report": f"[{r.folder}/report.md]({r.folder}/report.md)" if r.folder else "—",
             "reproduced": f"{sum(f.verdict == 'reproduced' for f in r.findings)} of {len(r.findings)}",
             "commit": ((r.provenance or {}).get("commit") or "—")[:12],
             "CPU": (r.provenance or {}).get("cpu") or "—"} for r in replicates]
    sections = [(f"Findings of the thesis over {len(seeds)} seeds", aggregate_markdown(aggregates)),
                ("Replicates", "Each seed's own report (its tables, tests and figures):\n\n"
                 + markdown_table(rows, ["seed", "report", "reproduced", "commit", "CPU"], {}))]
    report = write_report(out_dir, f"{title}: {len(seeds)} seeds", sections, [], data["config"], seeds[0], None,
                          metadata={"seeds": ", ".join(map(str, seeds))}, provenance=provenance)
    return [make, report]
