"""Ten simulated blindfolded teachers (§4.3): people holding the plug, blindfolded, acting on their own belief.

A teacher is told that it starts somewhere in the start region and that the socket is at the centre
of the wall (§4.3: the prior is assumed known). It never reads the true position. By job:

* :mod:`~pbdpomdp.envs.teachers.profiles` — the ten teachers' parameters (strategy, speeds, perception
  errors, confidence, ...), their groups and the worst two;
* :mod:`~pbdpomdp.envs.teachers.perception` — what a teacher feels and believes (perceived velocity,
  a coarse and a fine point-mass filter);
* :mod:`~pbdpomdp.envs.teachers.motion` — how its hand moves (the motion primitives);
* :mod:`~pbdpomdp.envs.teachers.strategies` — how it searches and connects (:class:`Teacher`).

The demonstration protocol that records their trials as a ``DemoSet`` (§4.3.1) is
:mod:`pbdpomdp.protocol`, a layer above this package and the data format's: no module of
:mod:`pbdpomdp.envs` imports the data format (tests/test_layers.py).
"""
from pbdpomdp.envs.teachers.perception import coarse_grid, fine_grid
from pbdpomdp.envs.teachers.profiles import GROUPS, PROFILES, STRATEGIES, WORST, TeacherProfile, teacher_ids
from pbdpomdp.envs.teachers.strategies import Teacher, make_teacher

__all__ = ["TeacherProfile", "Teacher", "PROFILES", "STRATEGIES", "GROUPS", "WORST", "make_teacher", "coarse_grid",
           "fine_grid", "teacher_ids"]


def __getattr__(name: str):
    # Temporary, for pbdpomdp/studies/search.py only: that file is being rewritten elsewhere and still
    # imports run_protocol from here. Resolved on access, so importing this package never imports
    # the data format. Delete once that file imports from pbdpomdp.protocol.
    if name == "run_protocol":
        import warnings

        warnings.warn("pbdpomdp.envs.teachers.run_protocol moved to pbdpomdp.protocol.run_protocol",
                      DeprecationWarning, stacklevel=2)
        from pbdpomdp.protocol import run_protocol

        return run_protocol
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
