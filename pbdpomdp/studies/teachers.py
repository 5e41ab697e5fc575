r"""The teachers' own statistics (§4.3.1 "Preliminary results", Appendix 4.8.1, Fig. 4.6 bottom).

From each demonstration (simulated by :func:`pbdpomdp.protocol.run_protocol`, or any recorded
:class:`~pbdpomdp.io.dataset.DemoSet` with the protocol's metadata) the study takes

* the time to find the socket's edge, t_edge = t[edge_at] − t[0] (the first socket contact), and the
  distance travelled until then, Σ ‖x_{t+1} − x_t‖ (true path; for recordings, the integrated
  velocity);
* the time to connect once the socket is found, t_connect = t[connected_at] − t[edge_at].

It reports them by group and socket (mean ± sd, median; "A*" is group A on socket B, "B*" group B on
socket A, as in Fig. 4.6), and tests, on the connected trials,

* the one-way ANOVA of t_connect on the socket type (``scipy.stats.f_oneway``, Table 4.1);
* the linear model of Eq. 4.8.1, t_connect = β0 + β1 group + β2 socket + β3 subject, subject a
  categorical factor (10 levels) — by least squares with numpy. Group is nested in subject (every
  subject belongs to one group), so the group column is a linear combination of the subject
  columns: the design has rank 1 + 1 + 9 = 11, not 12. We report honestly
  (i) the sequential (type I) table in the order group, socket, subject — what R's
  ``anova(lm(time ~ group + socket + subject))`` prints, where subject keeps 10 − 2 = 8 degrees of
  freedom after group; (ii) the type II table (each term against the model with every other term),
  where group has 0 degrees of freedom (not estimable given subject) and is marked aliased; and
  (iii) the nested test of group against the subjects within groups,
  F = (SS_group / 1) / (SS_subject(group) / 8). Every F = (ΔSS / Δdf) / (RSS_full / df_resid) from
  nested least-squares fits, p from the F distribution;
* the per-teacher distance to the socket's edge (a trial that never found it counts its whole path,
  a lower bound), to name the two worst teachers (§4.6.3).
"""
from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy import stats

from pbdpomdp import __version__
from pbdpomdp.protocol import PROTOCOL_TIME_LIMIT, protocol_schedule
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp._atomic import make_dirs
from pbdpomdp.studies.common.report import markdown_table, write_bytes_atomic, write_report
from pbdpomdp.studies.common.runner import Runner, Task
from pbdpomdp.studies.common.stats import ALPHA, Finding

__all__ = ["Config", "Results", "run", "from_demos", "trial_statistics", "group_table", "socket_anova",
           "linear_model", "teacher_table", "THESIS"]

log = logging.getLogger(__name__)

TITLE = "The teachers' own statistics (§4.3.1, Appendix 4.8.1)"

#: The thesis's figures (§4.3.1, Appendix 4.8.1) for comparison.
THESIS = {
    "time_to_edge": "9 ± 10 s (both groups, either socket)",
    "time_to_connect": "8 ± 7 s (group A, socket A); 12 ± 10 s (group B on socket A)",
    "anova_socket": "F = 13.9, p = 0.000232: socket A takes about 4 s longer than socket B",
}
_LABELS = {("A", "A"): "A", ("A", "B"): "A*", ("B", "B"): "B", ("B", "A"): "B*"}
_CHUNK = 3  # trials per task


@dataclass(frozen=True)
class Config:
    """The teachers study.

    Attributes
    ----------
    seed : int
        Root seed of the protocol (trial (t, k) is seeded by ``SeedSequence(seed, spawn_key=(t, k))``).
    trials_per_socket : int
        Trials of each teacher on each socket (15 in the thesis: 300 in all).
    teachers : tuple of int
        Which teachers take part (all ten by default).
    time_limit : float
        Seconds before a trial is abandoned.
    alpha : float
        Significance level of the verdicts.
    """

    seed: int = 0
    trials_per_socket: int = 15
    teachers: tuple[int, ...] = tuple(range(1, 11))
    time_limit: float = PROTOCOL_TIME_LIMIT
    alpha: float = ALPHA

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {self.seed!r}")
        if isinstance(self.trials_per_socket, bool) or not isinstance(self.trials_per_socket, (int, np.integer)) \
                or self.trials_per_socket < 1:
            raise ValueError(f"trials_per_socket must be a positive int, got {self.trials_per_socket!r}")
        teachers = tuple(int(t) for t in self.teachers)
        if not teachers or len(set(teachers)) != len(teachers) or any(t < 1 or t > 10 for t in teachers):
            raise ValueError(f"teachers must be distinct ids in 1..10, got {self.teachers!r}")
        object.__setattr__(self, "teachers", teachers)
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ValueError(f"time_limit must be positive, got {self.time_limit!r}")
        if not 0 < self.alpha < 1:
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha!r}")

    @classmethod
    def quick(cls) -> "Config":
        """A smoke run (about 20 s on two cores): four teachers, two trials per socket."""
        return cls(trials_per_socket=2, teachers=(1, 5, 6, 7), time_limit=60.0)

    def scaled(self, factor: float) -> "Config":
        """The same study with ``factor`` times the trials per socket (at least one)."""
        if not factor > 0:
            raise ValueError(f"factor must be positive, got {factor!r}")
        return replace(self, trials_per_socket=max(1, int(round(self.trials_per_socket * factor))))

    def to_json(self) -> dict:
        data = asdict(self)
        data["teachers"] = list(self.teachers)
        return data


# -- per trial ---------------------------------------------------------------------------------
def _path_length(demo: Demonstration, stop: int) -> float:
    if demo.true_position is not None:
        steps = np.diff(demo.true_position[:stop + 1], axis=0)
    else:  # a recording: integrate the measured velocity
        steps = demo.velocity[1:stop + 1] * np.diff(demo.time[:stop + 1])[:, None]
    return float(np.linalg.norm(steps, axis=1).sum())


def trial_statistics(demo: Demonstration) -> dict:
    """Times (s) and distances (m) of one demonstration; None where the event did not happen."""
    meta = demo.meta
    missing = [k for k in ("teacher", "group", "socket") if k not in meta]
    if missing:
        raise ValueError(f"demonstration meta lacks {missing} (found {sorted(meta)})")
    edge, connected = demo.edge_at, demo.connected_at
    t0 = float(demo.time[0])
    row = {
        "teacher": int(meta["teacher"]), "group": str(meta["group"]), "socket": str(meta["socket"]),
        "trial": meta.get("trial"), "label": _LABELS.get((str(meta["group"]), str(meta["socket"])), "?"),
        "success": connected is not None, "duration": float(demo.time[-1] - t0),
        "time_to_edge": None if edge is None else float(demo.time[edge] - t0),
        "distance_to_edge": None if edge is None else _path_length(demo, edge),
        "time_to_connect": None, "distance_to_connect": None,
        # the distance searched: to the edge, or the whole path of a trial that never found it (a lower bound)
        "distance_searched": _path_length(demo, len(demo) - 1 if edge is None else edge),
    }
    if edge is not None and connected is not None and connected >= edge:
        row["time_to_connect"] = float(demo.time[connected] - demo.time[edge])
        row["distance_to_connect"] = _path_length(demo, connected) - row["distance_to_edge"]
    return row


def _task(params: dict, rng: np.random.Generator) -> dict:
    """A few trials of one teacher: their statistics (JSON-able). Seeded by the protocol, not ``rng``."""
    from pbdpomdp.protocol import run_protocol

    demos = run_protocol(params["seed"], params["trials_per_socket"], teachers=[params["teacher"]],
                         time_limit=params["time_limit"], n_jobs=1, trial_numbers=params["trials"])
    return {"trials": [trial_statistics(d) for d in demos]}


# -- statistics ----------------------------------------------------------------------------------
def known_values(rows: Iterable[dict], key: str) -> np.ndarray:
    """The ``key`` values of ``rows`` that are known (not None), as a float array (n,)."""
    return np.array([r[key] for r in rows if r[key] is not None], dtype=float)


def _describe(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"n": 0, "mean": None, "sd": None, "median": None}
    return {"n": int(len(values)), "mean": float(values.mean()),
            "sd": float(values.std(ddof=1)) if len(values) > 1 else 0.0, "median": float(np.median(values))}


def group_table(trials: Sequence[dict]) -> list[dict]:
    """Time to the edge and to connect by group and socket (rows A, B*, A*, B, then all)."""
    out = []
    for label, (group, socket) in (("A", ("A", "A")), ("B*", ("B", "A")), ("A*", ("A", "B")), ("B", ("B", "B")),
                                   ("all", (None, None))):
        rows = [r for r in trials if group is None or (r["group"] == group and r["socket"] == socket)]
        if not rows:
            continue
        edge, connect = _describe(known_values(rows, "time_to_edge")), _describe(known_values(rows, "time_to_connect"))
        out.append({"label": label, "group": group or "both", "socket": socket or "both", "trials": len(rows),
                    "success_rate": float(np.mean([r["success"] for r in rows])),
                    **{f"edge_{k}": v for k, v in edge.items()}, **{f"connect_{k}": v for k, v in connect.items()}})
    return out


def socket_anova(trials: Sequence[dict]) -> dict:
    """One-way ANOVA of the time to connect (connected trials) on the socket type."""
    by_socket = {s: known_values([r for r in trials if r["socket"] == s], "time_to_connect") for s in ("A", "B")}
    out = {"n_A": int(len(by_socket["A"])), "n_B": int(len(by_socket["B"])), "F": None, "p": None,
           "mean_A": None, "mean_B": None, "difference": None}
    if min(len(v) for v in by_socket.values()) < 2:
        return out
    result = stats.f_oneway(by_socket["A"], by_socket["B"])
    out.update(F=float(result.statistic), p=float(result.pvalue), df=[1, int(sum(len(v) for v in by_socket.values()) - 2)],
               mean_A=float(by_socket["A"].mean()), mean_B=float(by_socket["B"].mean()),
               difference=float(by_socket["A"].mean() - by_socket["B"].mean()))
    return out


def _fit(columns: list[np.ndarray], y: np.ndarray) -> tuple[float, int]:
    """(residual sum of squares, rank) of the least-squares fit of y on the columns."""
    x = np.column_stack(columns)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    residual = y - x @ coef
    return float(residual @ residual), int(np.linalg.matrix_rank(x))


def linear_model(trials: Sequence[dict]) -> dict:
    """Eq. 4.8.1 on the connected trials: sequential (type I) and type II tables and the nested group test.

    Returns a dict with "n", "rank", "df_resid", "rss", "socket_effect" (β2: socket B minus A, s),
    "type1" and "type2" (rows: term, df, ss, F, p; aliased terms have df 0 and F, p None) and
    "group_nested" (F, p of group against subjects within groups).
    """
    rows = [r for r in trials if r["time_to_connect"] is not None]
    subjects = sorted({r["teacher"] for r in rows})
    out: dict[str, Any] = {"n": len(rows), "subjects": subjects}
    if len(rows) < len(subjects) + 4 or len({r["socket"] for r in rows}) < 2 or len({r["group"] for r in rows}) < 2:
        out["error"] = "too few connected trials, subjects, sockets or groups to fit the model"
        return out
    y = np.array([r["time_to_connect"] for r in rows])
    ones = np.ones(len(rows))
    terms = {
        "group": [np.array([r["group"] == "B" for r in rows], dtype=float)],
        "socket": [np.array([r["socket"] == "B" for r in rows], dtype=float)],
        "subject": [np.array([r["teacher"] == s for r in rows], dtype=float) for s in subjects[1:]],
    }
    order = ("group", "socket", "subject")

    def fit(names: Iterable[str]) -> tuple[float, int]:
        return _fit([ones] + [c for n in names for c in terms[n]], y)

    rss_full, rank_full = fit(order)
    df_resid = len(rows) - rank_full
    ms_resid = rss_full / df_resid if df_resid > 0 else float("nan")

    def row(term: str, ss: float, df: int) -> dict:
        if df <= 0 or df_resid <= 0:
            return {"term": term, "df": int(df), "ss": float(max(ss, 0.0)), "F": None, "p": None,
                    "note": "aliased (nested in subject)" if df <= 0 else ""}
        f = (ss / df) / ms_resid
        return {"term": term, "df": int(df), "ss": float(ss), "F": float(f), "p": float(stats.f.sf(f, df, df_resid)),
                "note": ""}

    type1, previous = [], fit(())
    for k, term in enumerate(order):
        current = fit(order[:k + 1])
        type1.append(row(term, previous[0] - current[0], current[1] - previous[1]))
        previous = current
    type2 = []
    for term in order:
        reduced = fit([t for t in order if t != term])
        type2.append(row(term, reduced[0] - rss_full, rank_full - reduced[1]))
    # group tested against the subjects within the groups (the error term of a between-subject factor)
    ss_group, df_group = type1[0]["ss"], type1[0]["df"]
    ss_subject, df_subject = type1[2]["ss"], type1[2]["df"]
    nested = {"F": None, "p": None, "df": [df_group, df_subject]}
    if df_group > 0 and df_subject > 0 and ss_subject > 0:
        f = (ss_group / df_group) / (ss_subject / df_subject)
        nested.update(F=float(f), p=float(stats.f.sf(f, df_group, df_subject)))
    x = np.column_stack([ones] + [c for n in order for c in terms[n]])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    out.update(rank=rank_full, df_resid=int(df_resid), rss=rss_full, socket_effect=float(coef[2]),
               type1=type1, type2=type2, group_nested=nested)
    return out


def teacher_table(trials: Sequence[dict]) -> list[dict]:
    """Per teacher: distance searched (to the edge; the whole path when it was never found) and time to the
    edge, time to connect, success (sorted by teacher); ``rank_worst`` 1 = longest median distance."""
    out = []
    for t in sorted({r["teacher"] for r in trials}):
        rows = [r for r in trials if r["teacher"] == t]
        distance = known_values(rows, "distance_searched")
        out.append({"teacher": t, "group": rows[0]["group"], "trials": len(rows),
                    "distance_median": float(np.median(distance)) if len(distance) else None,
                    "distance_mean": float(distance.mean()) if len(distance) else None,
                    "edge_median": _describe(known_values(rows, "time_to_edge"))["median"],
                    "connect_median": _describe(known_values(rows, "time_to_connect"))["median"],
                    "success_rate": float(np.mean([r["success"] for r in rows]))})
    ranked = sorted((r for r in out if r["distance_median"] is not None), key=lambda r: -r["distance_median"])
    for rank, r in enumerate(ranked, start=1):
        r["rank_worst"] = rank
    return out


# -- results -------------------------------------------------------------------------------------
@dataclass
class Results:
    """What :func:`run` produces (every field JSON-able)."""

    config: Config
    trials: list[dict]
    table: list[dict] = field(default_factory=list)
    anova: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    teachers: list[dict] = field(default_factory=list)
    edge_anova: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.table = group_table(self.trials)
        self.anova = socket_anova(self.trials)
        self.model = linear_model(self.trials)
        self.teachers = teacher_table(self.trials)
        edges = {s: known_values([r for r in self.trials if r["socket"] == s], "time_to_edge") for s in ("A", "B")}
        if min(len(v) for v in edges.values()) >= 2:
            result = stats.f_oneway(edges["A"], edges["B"])
            self.edge_anova = {"F": float(result.statistic), "p": float(result.pvalue)}

    @property
    def worst_two(self) -> list[int]:
        """The two teachers with the longest median distance to the socket's edge."""
        ranked = sorted((r for r in self.teachers if r.get("rank_worst")), key=lambda r: r["rank_worst"])
        return sorted(r["teacher"] for r in ranked[:2])

    def findings(self) -> list[Finding]:
        """The chapter's claims about its teachers, with our verdicts."""
        alpha = self.config.alpha
        out = []
        a = self.anova
        if a.get("p") is not None:
            longer = a["difference"] > 0
            verdict = "reproduced" if longer and a["p"] < alpha else ("partly" if longer else "not reproduced")
            out.append(Finding("teachers", "Connecting takes longer with socket A than with socket B (one-way ANOVA)",
                               "§4.3.1, App. 4.8.1 Table 4.1", verdict, a["p"],
                               f"mean A {a['mean_A']:.1f} s, B {a['mean_B']:.1f} s (A − B = {a['difference']:.1f} s; "
                               f"thesis: about 4 s), F = {a['F']:.2f}"))
        m = self.model
        if "type2" in m:
            socket = next(r for r in m["type2"] if r["term"] == "socket")
            significant = socket["p"] is not None and socket["p"] < alpha and m["socket_effect"] < 0
            out.append(Finding("teachers", "The socket difference remains significant with group and subject in the "
                               "model (Eq. 4.8.1)", "App. 4.8.1", "reproduced" if significant else "not reproduced",
                               socket["p"], f"type II F = {socket['F']:.2f}; β2 (socket B − A) = {m['socket_effect']:.1f} s"
                               if socket["F"] is not None else "not estimable"))
        if self.edge_anova:
            p = self.edge_anova["p"]
            out.append(Finding("teachers", "The time to find the socket's edge does not depend on the socket",
                               "§4.3.1", "reproduced" if p >= alpha else "not reproduced", p,
                               f"one-way ANOVA of the time to the edge on the socket, F = {self.edge_anova['F']:.2f}"))
        if len(self.teachers) >= 3:
            worst = self.worst_two
            wanted = sorted(t for t in (5, 7) if t in {r["teacher"] for r in self.teachers})
            verdict = "reproduced" if worst == wanted else ("partly" if set(worst) & set(wanted) else "not reproduced")
            out.append(Finding("teachers", "Teachers #5 and #7 are the worst two (distance to the socket's edge)",
                               "§4.6.3", verdict, None,
                               "median distance to the edge: " + ", ".join(
                                   f"#{r['teacher']} {r['distance_median']:.2f} m" for r in
                                   sorted(self.teachers, key=lambda r: -(r['distance_median'] or 0)))))
        return out

    def to_json(self) -> dict:
        return {"study": "teachers", "version": __version__, "config": self.config.to_json(), "thesis": THESIS,
                "table": self.table, "anova_socket": self.anova, "anova_edge_socket": self.edge_anova,
                "linear_model": self.model, "teachers": self.teachers, "worst_two": self.worst_two,
                "findings": [f.to_json() for f in self.findings()], "trials": self.trials}

    def summary_markdown(self) -> str:
        number = {"edge_mean": ".1f", "edge_sd": ".1f", "edge_median": ".1f", "connect_mean": ".1f",
                  "connect_sd": ".1f", "connect_median": ".1f", "success_rate": ".0%"}
        table = markdown_table(self.table, ["label", "group", "socket", "trials", "success_rate", "edge_mean", "edge_sd",
                                            "edge_median", "connect_mean", "connect_sd", "connect_median"], number)
        parts = ["Time to find the socket's edge and to connect once it is found [s] (mean, sd, median; the "
                 "connection times over the connected trials). A* = group A on socket B, B* = group B on "
                 f"socket A.\n\n{table}\n",
                 f"Thesis: {THESIS['time_to_edge']} to find the edge; {THESIS['time_to_connect']} to connect."]
        a = self.anova
        if a.get("F") is not None:
            parts.append(f"\nOne-way ANOVA of the time to connect on the socket: F({a['df'][0]}, {a['df'][1]}) = "
                         f"{a['F']:.2f}, p = {a['p']:.3g}; mean A {a['mean_A']:.1f} s, B {a['mean_B']:.1f} s "
                         f"(thesis: {THESIS['anova_socket']}).")
        m = self.model
        if "type1" in m:
            fmt = {"ss": ".1f", "F": ".2f", "p": ".3g"}
            parts.append(f"\nLinear model (Eq. 4.8.1) time = b0 + b1 group + b2 socket + b3 subject on {m['n']} "
                         f"connected trials: rank {m['rank']} (group is nested in subject, so its column is a sum "
                         f"of subject columns), residual df {m['df_resid']}, b2 (socket B − A) = "
                         f"{m['socket_effect']:.1f} s.\n\nSequential (type I, R's anova(lm)):\n\n"
                         + markdown_table(m["type1"], ["term", "df", "ss", "F", "p", "note"], fmt)
                         + "\n\nType II (each term given all others):\n\n"
                         + markdown_table(m["type2"], ["term", "df", "ss", "F", "p", "note"], fmt))
            g = m["group_nested"]
            if g["F"] is not None:
                parts.append(f"\nGroup against the subjects within groups: F({g['df'][0]}, {g['df'][1]}) = "
                             f"{g['F']:.2f}, p = {g['p']:.3g}.")
        elif "error" in m:
            parts.append(f"\nLinear model not fitted: {m['error']}.")
        teachers = markdown_table(self.teachers, ["teacher", "group", "trials", "distance_median", "distance_mean",
                                                  "edge_median", "connect_median", "success_rate", "rank_worst"],
                                  {"distance_median": ".2f", "distance_mean": ".2f", "edge_median": ".1f",
                                   "connect_median": ".1f", "success_rate": ".0%"})
        parts.append(f"\nPer teacher (distance [m] and times [s] to the socket's edge; rank 1 = longest distance); "
                     f"the worst two: {self.worst_two}.\n\n{teachers}\n")
        return "\n".join(parts)

    def save(self, out_dir: str | Path, provenance: dict | None = None) -> list[Path]:
        """Write results.json, figures/teachers.png and report.md into ``out_dir`` (atomically), with
        ``provenance`` (:func:`~pbdpomdp.studies.common.provenance.collect`, default this process's)."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        from pbdpomdp.studies.common.figures.teachers import save_figure
        from pbdpomdp.studies.common.provenance import collect

        provenance = provenance if provenance is not None else collect()
        results = write_bytes_atomic(out_dir / "results.json",
                                     json.dumps({**self.to_json(), "provenance": provenance}, indent=1).encode(),
                                     root=out_dir)
        make_dirs(out_dir / "figures", root=out_dir)  # a symlinked figures/ is refused, not followed
        figure = save_figure(self, out_dir / "figures" / "teachers.png")
        report = write_report(out_dir, TITLE,
                              [("Times and tests", self.summary_markdown())],
                              [("Fig. 4.6 (bottom): time to connect once the socket is found; time and distance "
                                "to the socket's edge per teacher", figure)],
                              self.config.to_json(), self.config.seed, self.findings(), provenance=provenance)
        return [results, figure, report]


# -- entry points ----------------------------------------------------------------------------------
def run(config: Config = Config(), runner: Runner | None = None) -> Results:
    """Simulate the protocol (tasks of three trials of one teacher, resumable through ``runner``'s store)
    and compute the statistics."""
    from pbdpomdp.envs.teachers import WORST

    shared = _shared_protocol(config)
    done = [trial_statistics(d) for d in shared] if shared is not None else []
    have = {(row["teacher"], row["trial"]) for row in done}
    schedule = [s for s in protocol_schedule(config.trials_per_socket, config.teachers)
                if (s.teacher, s.trial) not in have]
    if shared is not None:
        log.info("teachers: %d trials from the protocol already run in this process, %d to simulate",
                 len(done), len(schedule))
    if schedule:
        runner = runner or Runner()
        teachers = sorted({s.teacher for s in schedule}, key=lambda t: t not in WORST)  # the slowest first
        tasks = [Task(("teachers", f"t{t:02d}", f"trials{c[0]:02d}-{c[-1]:02d}"), _task,
                      {"seed": config.seed, "trials_per_socket": config.trials_per_socket, "teacher": t,
                       "trials": c, "time_limit": config.time_limit})
                 for t in teachers for c in _chunks([s.trial for s in schedule if s.teacher == t])]
        runner.open_store("teachers", config.to_json())
        results = runner.run(tasks, config.seed)
        done += [row for key in sorted(results) for row in results[key]["trials"]]
    # In the protocol's order (teacher, then trial) whichever part was simulated here.
    return _results(config, sorted(done, key=lambda row: (row["teacher"], row["trial"])))


def _chunks(trials: list[int]) -> list[list[int]]:
    """``trials`` (ascending) cut into runs of consecutive numbers of at most _CHUNK (one task each)."""
    chunks: list[list[int]] = []
    for k in trials:
        if chunks and k == chunks[-1][-1] + 1 and len(chunks[-1]) < _CHUNK:
            chunks[-1].append(k)
        else:
            chunks.append([k])
    return chunks


def _results(config: Config, trials: list[dict]) -> Results:
    trials = sorted(trials, key=lambda r: (r["teacher"], r["trial"] if r["trial"] is not None else 0))
    return Results(config, trials)


def _shared_protocol(config: Config) -> DemoSet | None:
    """The configured teachers' demonstrations of the protocol the search studies already ran in this
    process (:func:`pbdpomdp.studies.common.search.cached_teacher_demonstrations`: their socket-A
    trials, same seed, trials and time limit, every trial seeded by (teacher, trial), so they are
    trials this study would simulate), or None."""
    from pbdpomdp.studies.common.search import cached_teacher_demonstrations

    if config.time_limit != PROTOCOL_TIME_LIMIT:
        return None
    demos = cached_teacher_demonstrations(config.seed, config.trials_per_socket)
    if demos is None or not set(config.teachers) <= {int(d.meta["teacher"]) for d in demos}:
        return None
    return demos.select(teacher=list(config.teachers))


def from_demos(demos: DemoSet, config: Config | None = None) -> Results:
    """The statistics of an existing set of demonstrations (simulated or recorded) with the protocol's meta."""
    if not isinstance(demos, DemoSet):
        raise ValueError(f"demos must be a DemoSet, got {type(demos).__name__}")
    if len(demos) == 0:
        raise ValueError("demos holds no demonstration")
    trials = [trial_statistics(d) for d in demos]
    if config is None:
        teachers = tuple(sorted({r["teacher"] for r in trials}))
        config = Config(seed=int(demos.meta.get("seed", 0)), teachers=teachers,
                        trials_per_socket=int(demos.meta.get("trials_per_socket", 1)))
    return Results(config, trials)
