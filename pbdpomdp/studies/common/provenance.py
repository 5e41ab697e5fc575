"""Where a result was computed: the code, the libraries, the CPU and the target numba compiled for.

A study is deterministic for given code, seed and config on one machine, but floating point differs
between CPUs and library builds, and a search is chaotic (its last bits grow into other paths), so
every ``results.json`` and report states the provenance of its numbers (:func:`collect`):

* ``package``: pbdpomdp's version; ``commit`` and ``dirty`` (tracked files changed) when the package
  runs from a git checkout (``git`` with a timeout; no checkout, no git or a timeout -> null);
* ``libraries``: the versions of numpy, scipy, numba, llvmlite, scikit-learn, mujoco and dm_control
  (:mod:`importlib.metadata`; not installed -> null);
* ``cpu``: the CPU model (``/proc/cpuinfo``'s "model name", else :func:`platform.processor`);
  ``numba_target``: the CPU name numba compiles for (``NUMBA_CPU_NAME`` if set, else llvmlite's host
  CPU name);
* ``platform`` and ``python``.

A results folder resumed under other provenance is reported, never silently mixed:
:func:`differences` names what changed and :func:`describe` words it for one line ("commit X, CPU Y").
"""
from __future__ import annotations

import copy
import functools
import platform
import subprocess
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["collect", "differences", "describe", "markdown_lines", "LIBRARIES", "KEYS"]

#: Distributions whose versions are recorded (their names on the package index).
LIBRARIES = ("numpy", "scipy", "numba", "llvmlite", "scikit-learn", "mujoco", "dm_control")
#: The keys of a provenance record, in the order they are printed.
KEYS = ("package", "commit", "dirty", "libraries", "cpu", "numba_target", "platform", "python")
_GIT_TIMEOUT = 5.0  # s: a hung git (network file system, a lock) must not hang a study


def collect(resumed_from: Sequence[str] = ()) -> dict[str, Any]:
    """This process's provenance (a fresh copy; see the module docstring for the keys), with
    ``resumed_from``: notes on results read back that were written under other provenance
    (:meth:`~pbdpomdp.studies.common.runner.Runner.resumed_from`, one line each)."""
    return {**copy.deepcopy(_collect()), "resumed_from": list(dict.fromkeys(resumed_from))}


@functools.lru_cache(maxsize=1)
def _collect() -> dict[str, Any]:
    from pbdpomdp import __version__

    commit, dirty = _git()
    return {"package": __version__, "commit": commit, "dirty": dirty,
            "libraries": {name: _version(name) for name in LIBRARIES},
            "cpu": _cpu_model(), "numba_target": _numba_target(),
            "platform": platform.platform(), "python": platform.python_version()}


def _version(name: str) -> str | None:
    for candidate in (name, name.replace("_", "-")):
        try:
            return metadata.version(candidate)
        except metadata.PackageNotFoundError:
            continue
    return None


def _git() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout the package runs from, or (None, None)."""
    package = Path(__file__).resolve().parents[3]  # .../<checkout>/pbdpomdp/studies/common -> <checkout>

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(package), *args], capture_output=True, text=True,
                                  timeout=_GIT_TIMEOUT, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    # Only the package's own checkout counts (an installed copy inside some other repository does not).
    if top is None or Path(top).resolve() != package or not (package / "pbdpomdp" / "__init__.py").is_file():
        return None, None
    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return commit, (None if status is None else bool(status))


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip() or None
    except OSError:
        pass
    return platform.processor() or None


def _numba_target() -> str | None:
    try:
        import numba
        from llvmlite import binding
    except ImportError:
        return None
    configured = getattr(numba.config, "CPU_NAME", None)  # NUMBA_CPU_NAME: what the kernels target if set
    return str(configured) if configured else binding.get_host_cpu_name()


def differences(old: Mapping[str, Any] | None, new: Mapping[str, Any]) -> dict[str, Any]:
    """{key: old value} of the :data:`KEYS` on which ``old`` differs from ``new`` (libraries
    by name: ``"numpy"`` etc.); ``old`` None or empty (written before provenance was recorded) gives
    ``{"provenance": None}``."""
    if not old:
        return {"provenance": None}
    out: dict[str, Any] = {}
    for key in KEYS:
        if key == "libraries":
            before, now = old.get(key) or {}, new.get(key) or {}
            out.update({name: before.get(name) for name in sorted(set(before) | set(now))
                        if before.get(name) != now.get(name)})
        elif old.get(key) != new.get(key):
            out[key] = old.get(key)
    return out


def describe(changed: Mapping[str, Any]) -> str:
    """``differences``'s result in words: "commit 1dccafe (dirty), CPU AMD EPYC, numpy 2.4.6"."""
    if "provenance" in changed:
        return "provenance not recorded (written by an older pbdpomdp)"
    words = []
    for key, value in changed.items():
        if key == "commit":
            words.append(f"commit {str(value)[:12] if value else 'none (not a checkout)'}")
        elif key == "dirty":
            words.append("with uncommitted changes" if value else "without uncommitted changes")
        elif key == "cpu":
            words.append(f"CPU {value}")
        elif key == "numba_target":
            words.append(f"numba target {value}")
        elif key == "package":
            words.append(f"pbdpomdp {value}")
        else:
            words.append(f"{key} {value}")
    return ", ".join(words)


def markdown_lines(provenance: Mapping[str, Any]) -> str:
    """The report header's provenance bullet points (one line each)."""
    commit = provenance.get("commit")
    code = "not a git checkout" if commit is None else (
        f"{commit[:12]}" + (" (uncommitted changes)" if provenance.get("dirty") else ""))
    libraries = ", ".join(f"{k} {v if v is not None else '—'}" for k, v in (provenance.get("libraries") or {}).items())
    lines = [f"- commit: {code}", f"- libraries: {libraries}",
             f"- CPU: {provenance.get('cpu')}; numba target: {provenance.get('numba_target')}",
             f"- platform: {provenance.get('platform')}, Python {provenance.get('python')}"]
    for note in provenance.get("resumed_from") or ():
        lines.append(f"- **{note}**")
    return "\n".join(lines) + "\n"
