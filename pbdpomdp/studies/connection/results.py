"""The connection study's results: the distances table, pairwise tests and JSON (:class:`ConnectionResults`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pbdpomdp.studies.common.report import markdown_table
from pbdpomdp.studies.common.results import SearchResults
from pbdpomdp.studies.common.stats import pairwise, summarise


def connected_distances(records: list[dict]) -> np.ndarray:
    """Distances (N,) m of the connected rollouts among ``records``."""
    return np.array([r["distance"] for r in records if r["connected"]], dtype=float)


def _tilts(records: list[dict]) -> dict:
    """The median and largest over ``records`` of each robot search's largest plug tilt, degrees
    (None for the teachers' trials and for results of versions that did not measure it)."""
    tilts = [r["max_tilt"] for r in records if r.get("max_tilt") is not None]
    if not tilts:
        return {"tilt_median": None, "tilt_max": None}
    degrees = np.degrees(np.array(tilts, dtype=float))
    return {"tilt_median": float(np.median(degrees)), "tilt_max": float(degrees.max())}


@dataclass
class ConnectionResults(SearchResults):
    """Results of the connection study; ``grouped`` is {socket: {policy or "Human": [valid rollouts]}}
    (unstable rollouts are left out and counted in ``extra["unstable"]``)."""

    def table(self) -> list[dict]:
        rows = []
        unstable = self.extra.get("unstable", {})
        for socket, by_policy in self.grouped.items():
            for policy, records in by_policy.items():
                d = connected_distances(records)
                row = {"socket": socket, "policy": policy, "n": len(records), "connected": len(d),
                       "success": len(d) / len(records) if records else None,
                       "unstable": int(unstable.get(socket, {}).get(policy, 0)),
                       "median": None, "q1": None, "q3": None, "iqr": None, **_tilts(records)}
                if len(d):
                    s = summarise(d)
                    row.update(median=s["median"], q1=s["q1"], q3=s["q3"], iqr=s["iqr"])
                rows.append(row)
        return rows

    def pairwise(self) -> list[dict]:
        rows = []
        for socket, by_policy in self.grouped.items():
            groups = {p: connected_distances(r) for p, r in by_policy.items()}
            for row in pairwise({p: d for p, d in groups.items() if len(d) > 0}):
                rows.append({"socket": socket, **row})
        return rows

    def to_json(self) -> dict:
        from pbdpomdp import __version__

        return {
            "study": self.study, "version": __version__, "config": self.config.to_json(),
            "distances": self.table(), "pairwise": self.pairwise(),
            "findings": [f.to_json() for f in self.findings],
            "rollouts": {s: {p: [{k: v for k, v in r.items() if k not in ("path", "samples")} for r in rs]
                             for p, rs in by_policy.items()} for s, by_policy in self.grouped.items()},
            **self.extra,
        }

    def summary_markdown(self) -> str:
        settings = self.config.connection
        formats = {"median": ".3f", "iqr": ".3f", "success": ".0%", "tilt_median": ".1f", "tilt_max": ".1f"}
        text = markdown_table(self.table(), ["socket", "policy", "n", "connected", "success", "median", "iqr",
                                             "unstable", "tilt_median", "tilt_max"], formats)
        pairs = markdown_table(self.pairwise(), ["socket", "a", "b", "median_a", "median_b", "p", "p_holm"],
                               {"median_a": ".3f", "median_b": ".3f", "p": ".3g", "p_holm": ".3g"})
        unstable = sum(v for by_policy in self.extra.get("unstable", {}).values() for v in by_policy.values())
        return ("Distance travelled from the first contact with the socket until connection [m] (median and "
                "interquartile range over the connected runs; success = connected within "
                f"{settings.time_limit:g} s for the robot, {settings.teacher_time_limit:g} s for the simulated "
                f"teachers; n counts the runs that stayed numerically stable; tilt: the median and largest over the "
                f"robot's searches of each one's largest plug tilt [°], orientation {settings.orientation!r}). "
                f"Unstable simulations, left out: "
                f"{unstable}.\n\n{text}\n\nPairwise two-sided Mann-Whitney U on the connected runs' distances, "
                f"Holm-corrected within each socket:\n\n{pairs}\n")
