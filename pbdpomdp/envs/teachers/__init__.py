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
