"""What a person holding the plug takes for contact: h(φ) of the F/T sensor corrected for the hand-held
plug's own forces (:class:`FeltFeature`).

The environments report h(φ) (:func:`~pbdpomdp.world.feature_from_wrench`) of the wrench the sensor
reads. On the hand-held plug (``"handheld-socket"``) that wrench holds forces the kinematic world's
synthetic wrench does not have — the plug's and holder's inertia, the drag of sliding along an edge —
which h(φ) reads as edges; a simulated teacher feels through :class:`FeltFeature` instead.
"""
from __future__ import annotations

from pbdpomdp.world import ContactFeature

__all__ = ["FeltFeature"]


class FeltFeature:
    """What a person holding the plug takes for an edge, from h(φ) and the wrench φ (N, wall frame).

    Two corrections of the edge bits (the surface bit is kept as read), both for forces the hand-held
    plug's F/T sensor reads that the kinematic world's synthetic wrench does not have:

    * inertia: an edge bit counts only once it has lasted ``persistence`` consecutive samples. A
      teacher who sets off along the wall at 0.1-0.2 m/s reads 2-4 N of the plug's and holder's
      inertia for a sample or two, which h(φ) reports as an edge; a person knows the jolt of their
      own hand from an edge that keeps resisting.
    * friction: of two edge bits on the two lateral axes, the weaker one counts only when its force
      exceeds ``friction`` times the stronger one. Pushed into a socket's side at 5-8 N while sliding
      along it, the drag (μ = 0.2) passes h(φ)'s 1 N threshold and reads as a second edge, i.e. an
      inner corner, which only the inside of socket A's ring explains: the teachers then believed
      themselves on the socket's face while beside it on the wall. A person feels a drag along the
      wall they push against, not a second wall.

    Without these the teachers lost their belief at the first move and at the first contact with the
    socket (1 of 10 connected on socket A in the connection study).

    Parameters
    ----------
    persistence : int
        Samples (control steps) an edge bit must last to be felt (at least 1).
    friction : float
        Ratio of the lateral forces below which the weaker edge is taken for drag (0: never).

    Calling it with an observation (a mapping with "feature", the int code 0..31, and "wrench", (6,)
    N and N m) returns the observation itself when nothing changed, else a copy with the felt
    "feature"; it keeps the run of the last edge bits, so one instance serves one episode.
    """

    _Y_BITS = int(ContactFeature.EDGE_POS_Y | ContactFeature.EDGE_NEG_Y)
    _Z_BITS = int(ContactFeature.EDGE_POS_Z | ContactFeature.EDGE_NEG_Z)

    def __init__(self, persistence: int, friction: float) -> None:
        self.persistence = max(1, int(persistence))
        self.friction = float(friction)
        self._run = 0
        self._edges = 0

    def __call__(self, observation: dict) -> dict:
        feature = int(observation["feature"])
        edges = feature & ~int(ContactFeature.SURFACE)
        if edges & self._Y_BITS and edges & self._Z_BITS and self.friction > 0:
            fy, fz = abs(float(observation["wrench"][1])), abs(float(observation["wrench"][2]))
            if fz <= self.friction * fy:
                edges &= ~self._Z_BITS
            elif fy <= self.friction * fz:
                edges &= ~self._Y_BITS
        self._run = self._run + 1 if edges and edges == self._edges else (1 if edges else 0)
        self._edges = edges
        felt = (feature & int(ContactFeature.SURFACE)) | (edges if self._run >= self.persistence else 0)
        return observation if felt == feature else {**observation, "feature": felt}
