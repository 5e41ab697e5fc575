"""Colours and line styles fixed per policy, so that every figure reads the same.

GMM orange, Q-EM gold, Greedy blue, Spiral green, teachers / humans / groups grey, anything else from
a cycle (:func:`policy_styles`); names that share a colour (e.g. "GMM #5" and "GMM #7") are told
apart by hatching (box plots) or line style (paths).
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from matplotlib.lines import Line2D

#: Colours of the named policies (matched on the start of the lower-case name without spaces,
#: hyphens or underscores: "Q-EM #5" is Q-EM).
POLICY_COLOURS = {"qem": "#e6b800", "gmm": "tab:orange", "greedy": "tab:blue", "spiral": "tab:green"}
_HUMAN_WORDS = ("teacher", "human", "group")
_HUMAN_COLOUR = "0.6"
#: Colours given in turn to the names that are neither a named policy nor human.
OTHER_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:cyan", "tab:olive", "tab:red")
#: Box hatches of the same-coloured policies, by variant.
HATCHES = ("", "//", "\\\\", "xx", "..", "oo")
_LINESTYLES = ("-", "--", ":", "-.")


def policy_styles(names: Sequence[str]) -> dict[str, tuple[str, int]]:
    """Colour and variant index of each policy name, ``{name: (colour, variant)}``.

    ``variant`` counts the earlier names with the same colour (0 for the first); it selects a hatch
    (box plots) or a line style (paths) so that same-coloured policies stay distinguishable.
    """
    styles: dict[str, tuple[str, int]] = {}
    used: dict[str, int] = {}
    n_other = 0
    for name in names:
        if name in styles:
            continue
        key = re.sub(r"[\s_\-]", "", str(name).lower())
        colour = next((c for prefix, c in POLICY_COLOURS.items() if key.startswith(prefix)), None)
        if colour is None and any(word in key for word in _HUMAN_WORDS):
            colour = _HUMAN_COLOUR
        if colour is None:
            colour = OTHER_COLOURS[n_other % len(OTHER_COLOURS)]
            n_other += 1
        styles[name] = (colour, used.get(colour, 0))
        used[colour] = used.get(colour, 0) + 1
    return styles


def line_style(variant: int) -> str:
    """The matplotlib line style of a policy's ``variant`` (see :func:`policy_styles`)."""
    return _LINESTYLES[variant % len(_LINESTYLES)]


def legend_lines(styles: Mapping[str, tuple[str, int]], names: Sequence[str]) -> list[Line2D]:
    """Legend handles, one line per name in ``names``, coloured and styled by ``styles``."""
    return [Line2D([], [], color=styles[n][0], ls=line_style(styles[n][1]), lw=2, label=n) for n in names]
