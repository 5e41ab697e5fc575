r"""Figures of the search-phase studies (§4.4-§4.6), drawn with matplotlib into PNG files.

Every function takes the data to draw and an output path, writes one PNG (atomically: rendered in
memory, then written to a temporary file that is renamed over the target) and returns the path. The
figures are built on :class:`matplotlib.figure.Figure` directly, never through ``pyplot``, so no
global state or GUI backend is touched. Nothing is printed.

What each draws (figure numbers of the chapter), by module:

* :mod:`.boxplots` — :func:`distance_boxplot`, distance travelled until the socket's edge, grouped
  by condition, one box per policy (Fig. 4.15, 4.16, 4.20, 4.22, 4.25, 4.26); :func:`teacher_times`,
  the teachers' times per group and socket (Fig. 4.6, bottom).
* :mod:`.paths` — :func:`trajectories`, true plug paths, wall seen from the front and from above
  (Fig. 4.13, 4.21, 4.23); :func:`visit_density`, 2-D histogram of the visited (y, z) per policy
  (Fig. 4.13, third column), counted by :func:`visit_histogram`.
* :mod:`.contacts` — :func:`first_contacts`, first wall contacts with fitted 2-sigma ellipses
  (:func:`covariance_ellipse`, Fig. 4.14).
* :mod:`.value` — :func:`value_function`, the critic's value :math:`\hat V^\pi` over the most likely
  state :math:`\hat x` (Fig. 4.8; LWR value of Eq. 4.4.3-4.4.4 after fitted policy evaluation, Alg. 1).
* :mod:`.vector_fields` — :func:`policy_vector_fields`, the GMR direction field
  :math:`\mathbb{E}\{\pi_\theta(\dot x | b)\}` (Eq. 4.5.1) on the wall plane at fixed entropies, and
  with the entropy marginalised out (Fig. 4.10).
* :mod:`.demonstrations` — :func:`best_worst_demonstrations`, the demonstrations that gain the most
  and least value (Fig. 4.9), chosen by :func:`best_and_worst`.
* :mod:`.rounds` — the improvement rounds' distance and success against the round, and the critic's
  drift across rounds (imported from there by :mod:`pbdpomdp.studies.rounds`).

What they share: :mod:`.canvas` (PNG path, figure size, atomic save), :mod:`.checks` (input checks),
:mod:`.style` (colours fixed per policy: :data:`POLICY_COLOURS`, :func:`policy_styles`) and
:mod:`.views` (the wall's front and top views, and which way their axes point).
"""
from __future__ import annotations

from pbdpomdp.studies.common.figures.boxplots import distance_boxplot, teacher_times
from pbdpomdp.studies.common.figures.contacts import covariance_ellipse, first_contacts
from pbdpomdp.studies.common.figures.demonstrations import best_and_worst, best_worst_demonstrations
from pbdpomdp.studies.common.figures.paths import trajectories, visit_density, visit_histogram
from pbdpomdp.studies.common.figures.style import POLICY_COLOURS, policy_styles
from pbdpomdp.studies.common.figures.value import value_function
from pbdpomdp.studies.common.figures.vector_fields import policy_vector_fields

__all__ = [
    "POLICY_COLOURS",
    "policy_styles",
    "covariance_ellipse",
    "distance_boxplot",
    "trajectories",
    "visit_density",
    "first_contacts",
    "visit_histogram",
    "best_and_worst",
    "value_function",
    "policy_vector_fields",
    "best_worst_demonstrations",
    "teacher_times",
]
