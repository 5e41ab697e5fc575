"""The PMF's per-step belief (``_belief_floats`` / ``_belief_from``) and the replay's unvalidated path
give exactly what ``belief()`` and the public methods give."""
import numpy as np
import pytest

from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.io.dataset import Demonstration
from pbdpomdp.world import Box, World

PRIOR = Box((0.0, 0.1, 0.05), (0.06, 0.2, 0.15))


def same_belief(a, b):
    assert type(a) is type(b)
    for name in ("map_position", "mean", "covariance"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
        assert not x.flags.writeable
    assert a.entropy == b.entropy and type(a.entropy) is float


def random_walk(rng, n):
    """Velocities (m/s) heading to the wall and along it, with contact-like features now and then."""
    velocity = rng.normal([-0.03, 0.0, 0.0], 0.03, (n, 3))
    velocity[rng.random(n) < 0.05] = 0.0
    feature = np.where(rng.random(n) < 0.7, 0, rng.integers(0, 32, n))
    return velocity, feature


@pytest.mark.parametrize("entropy", ["gaussian", "exact"])
@pytest.mark.parametrize("threshold", [0.0, ACTIVE_THRESHOLD])
def test_belief_floats_are_belief(entropy, threshold):
    world = World.default("A").with_socket_at(0.05, 0.0)
    filt = PointMassFilter(world, Grid.standard(0.02), active_threshold=threshold, entropy=entropy)
    rng = np.random.default_rng(11)
    filt.reset(PRIOR)
    x, y, z, h, parts = filt._belief_floats()  # straight after the reset
    same_belief(filt._belief_from(parts), filt.belief())
    velocity, feature = random_walk(rng, 300)
    for v, f in zip(velocity, feature):
        filt.predict(v, 0.01)
        if rng.random() < 0.5:
            filt.update(int(f))
        x, y, z, h, parts = filt._belief_floats()
        reference = filt.belief()
        assert [x, y, z, h] == [*reference.map_position.tolist(), reference.entropy]
        assert np.array_equal(reference.as_vector(), np.array([x, y, z, h]))
        same_belief(filt._belief_from(parts), reference)
        x2, *_ = filt._belief_floats()  # asking again changes nothing
        assert x2 == x


def demo(rng, n=400):
    velocity, feature = random_walk(rng, n)
    time = np.cumsum(rng.uniform(0.005, 0.02, n))
    return Demonstration(time, velocity, np.zeros((n, 3)), np.zeros((n, 6)), feature)


class PublicOnly(PointMassFilter):
    """A PMF whose public methods are overridden (and so called): the replay's validated path."""

    def predict(self, velocity, dt):
        super().predict(velocity, dt)

    def update(self, feature):
        return super().update(feature)

    def belief(self):
        return super().belief()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_replay_shortcuts_give_the_public_path_beliefs(seed):
    world = World.default("A")
    d = demo(np.random.default_rng(seed))
    grid = Grid.standard(0.02)
    fast = d.with_beliefs(PointMassFilter(world, grid, active_threshold=ACTIVE_THRESHOLD)).belief
    public = d.with_beliefs(PublicOnly(world, grid, active_threshold=ACTIVE_THRESHOLD)).belief
    assert fast.shape == public.shape == (len(d), 4) and fast.dtype == public.dtype
    assert np.array_equal(fast, public)
    one = Demonstration(d.time[:1], d.velocity[:1], d.angular_velocity[:1], d.wrench[:1], d.feature[:1])
    assert np.array_equal(one.with_beliefs(PointMassFilter(world, grid)).belief,
                          one.with_beliefs(PublicOnly(world, grid)).belief)


def test_replay_of_an_infinite_interval_is_refused_as_before():
    with np.errstate(over="ignore"):  # time differences overflow to inf
        d = Demonstration(np.array([-1e308, 1e308]), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 6)), [0, 0])
        with pytest.raises(ValueError, match="dt must be finite"):
            d.with_beliefs(PointMassFilter(World.default("A"), Grid.standard(0.02)))


def test_blur_of_the_active_box_is_the_whole_grid_blur():
    """The recovery's Gaussian blur restricted to the mass's box: the whole-grid filter's floats."""
    from scipy import ndimage

    from pbdpomdp.estimation.pmf import _blur

    rng = np.random.default_rng(12)
    for trial in range(120):
        shape = tuple(int(n) for n in rng.integers(1, 40, size=3))
        lo = [int(rng.integers(0, n)) for n in shape]
        hi = [int(rng.integers(l + 1, min(n, l + 8) + 1)) for l, n in zip(lo, shape)]
        bbox = np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]], dtype=np.int64)
        pdf = np.zeros(shape)
        block = rng.random(tuple(h - l for l, h in zip(lo, hi))) ** 4
        block[rng.random(block.shape) < 0.3] = 0.0
        pdf[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]] = block
        sigma = float(rng.choice([0.3, 1.0, 2.0, 2.5, 4.0, 8.0, 30.0]))
        out = rng.random(shape)  # overwritten everywhere
        _blur(pdf, bbox, sigma, out)
        assert np.array_equal(out, ndimage.gaussian_filter(pdf, sigma, mode="constant", truncate=3.0))
