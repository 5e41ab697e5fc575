"""The kinematic search world: kernels vs twins vs World, physics of the contacts, dm_env conformance."""
import dm_env
import numpy as np
import pytest

from pbdpomdp.envs import _contact as C
from pbdpomdp.envs import registry as env_registry
from pbdpomdp.envs.search import OBSERVATION_KEYS, SearchConfig, SearchEnv
from pbdpomdp.world import HOLE_RADIUS, PLUG_TIPS, World, feature_from_wrench

WORLDS = [World.default("A"), World.default("B"), World.default("C"),
          World.default("A").with_socket_at(0.25, 0.1), World.default("B").with_socket_at(-0.3, -0.12)]
TIPS = np.ascontiguousarray(PLUG_TIPS, dtype=float)
WORK = np.array([[-0.1, -0.7, -0.5], [0.8, 0.7, 0.5]])


def boxes(world):
    return (np.ascontiguousarray([b.lower for b in world.solids]),
            np.ascontiguousarray([b.upper for b in world.solids]))


def near_surface_points(world, rng, n):
    """Random plug centres within a few mm of the wall, the socket and its features (and some free ones)."""
    centre = world.socket_position
    pts = [
        centre + rng.uniform([-0.002, -0.07, -0.07], [0.06, 0.07, 0.07], (n, 3)),
        rng.uniform([-0.03, -0.45, -0.25], [0.02, 0.45, 0.25], (n // 2, 3)),
    ]
    # exactly on the coordinates of box faces, offset by the tips (the boundary cases)
    faces = np.concatenate([[b.lower, b.upper] for b in world.solids])
    snap = faces[rng.integers(0, len(faces), n)] - PLUG_TIPS[rng.integers(0, 3, n)]
    mixed = pts[0][:n].copy()
    axis = rng.integers(0, 3, n)
    mixed[np.arange(n), axis] = snap[np.arange(n), axis]
    pts.append(mixed)
    return np.concatenate(pts)


@pytest.mark.parametrize("world", WORLDS, ids=lambda w: f"{w.socket}{w.socket_position[1:].tolist()}")
def test_contact_codes_agree_with_world(world):
    rng = np.random.default_rng(1)
    lower, upper = boxes(world)
    points = near_surface_points(world, rng, 3000)
    free = world.is_free(points)
    points = points[free]
    expected = world.contact_feature(points)
    expected_socket = world.socket_contact(points)
    band = world.contact_distance
    for p, e, s in zip(points, expected, expected_socket):
        every, socket = C.contact_codes(p, world.pieces("solids"), TIPS, band, world.contact_reach, 1)
        assert every == e
        assert (socket != 0) == s
    # both edge and surface codes occur in the sample
    assert len(np.unique(expected)) >= 6


def test_wrench_feature_agrees_with_feature_from_wrench():
    rng = np.random.default_rng(2)
    wrenches = np.concatenate([rng.normal(0, 3, (4000, 6)), rng.uniform(-1.2, 1.2, (2000, 6)),
                               np.array([[1.0, 0, 0, 0, 0, 0], [0, -1.0, 0, 0, 0, 0], [0.9, 0.3, 0, 0, 0, 0],
                                         [7.0, -7.0, 7.0, 0, 0, 0]])])
    expected = feature_from_wrench(wrenches)
    got = np.array([C.wrench_feature(w) for w in wrenches])
    twin = np.array([C.wrench_feature_numpy(w) for w in wrenches])
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(twin, expected)


@pytest.mark.parametrize("world", WORLDS[:3], ids=lambda w: w.socket)
def test_connected_agrees_with_world(world):
    rng = np.random.default_rng(3)
    centre = world.socket_position + np.array([world.socket_face_x - world.socket_position[0], 0, 0])
    points = centre + rng.uniform([-0.002, -0.004, -0.004], [0.002, 0.004, 0.004], (2000, 3))
    holes = np.ascontiguousarray(world.holes)
    for p in points:
        expected = world.is_connected(p)
        args = (p, holes, TIPS, world.socket_face_x, HOLE_RADIUS, world.contact_distance)
        assert C.connected(*args) == expected == C.connected_numpy(*args)
    assert 0 < sum(world.is_connected(p) for p in points) < len(points)


def swept_move(world, x, displacement, increment=1e-4):
    """Reference projection: per axis, march in 0.1 mm increments (thinner than any bar) while the plug
    stays free (World.is_free), then bisect the last increment."""
    x = x.copy()
    for axis in range(3):
        d = displacement[axis]
        n = max(int(np.ceil(abs(d) / increment)), 1)
        done = 0.0
        for i in range(1, n + 1):
            probe = x.copy()
            probe[axis] += d * i / n
            if not world.is_free(probe):
                lo, hi = (i - 1) / n, i / n
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    probe = x.copy()
                    probe[axis] += mid * d
                    lo, hi = (mid, hi) if world.is_free(probe) else (lo, mid)
                done = lo
                break
        else:
            done = 1.0
        x[axis] += done * d
    return x


@pytest.mark.parametrize("world", WORLDS[:3], ids=lambda w: w.socket)
def test_resolve_move_is_the_projection_onto_the_surface(world):
    rng = np.random.default_rng(4)
    lower, upper = boxes(world)
    points = near_surface_points(world, rng, 300)
    points = points[world.is_free(points)][:200]
    out, blocked = np.empty(3), np.empty(3)
    out2, blocked2 = np.empty(3), np.empty(3)
    cut = 0
    for i, p in enumerate(points):
        if i % 2:  # half of the moves start from a plug resting on the surface below it
            C.resolve_move(p, np.array([-0.1, 0.0, 0.0]), lower, upper, TIPS, WORK[0], WORK[1], 1e-9, out, blocked)
            p = out.copy()
        d = rng.normal([-0.002, 0.0, 0.0], 0.006)
        C.resolve_move(p, d, lower, upper, TIPS, WORK[0], WORK[1], 1e-9, out, blocked)
        C.resolve_move_numpy(p, d, lower, upper, TIPS, WORK[0], WORK[1], 1e-9, out2, blocked2)
        np.testing.assert_allclose(out, out2, atol=2e-9)
        np.testing.assert_array_equal(blocked, blocked2)
        assert world.is_free(out)
        np.testing.assert_allclose(out, swept_move(world, p, d), atol=1e-8)
        cut += bool(np.any(blocked))
    assert cut > 60  # the sample does exercise blocked moves


def test_advance_matches_twin_over_a_random_walk():
    world = World.default("B")
    lower, upper = boxes(world)
    pieces = world.pieces("solids")
    env = SearchEnv(SearchConfig(socket="B"))
    params = env._params
    rng = np.random.default_rng(5)
    state_a = np.zeros(C.N_STATE)
    state_a[0:3] = [0.03, 0.02, 0.01]
    state_b = state_a.copy()
    out_a, out_b = np.zeros(C.N_OUT), np.zeros(C.N_OUT)
    holes = np.ascontiguousarray(world.holes)
    codes = set()
    for _ in range(1500):
        command = rng.normal([-0.02, 0, 0], 0.06)
        noise = rng.standard_normal(C.N_NOISE)
        ra = C.advance(state_a, command, lower, upper, pieces, TIPS, WORK, holes, params, noise, out_a)
        rb = C.advance_numpy(state_b, command, lower, upper, pieces, TIPS, WORK, holes, params, noise, out_b)
        assert ra == rb
        np.testing.assert_allclose(state_a, state_b, atol=1e-8)
        np.testing.assert_allclose(out_a, out_b, atol=1e-6)
        state_b[:] = state_a  # keep nm-level margin differences from accumulating
        assert world.is_free(state_a[0:3])
        codes.add(ra[0])
    assert len(codes) >= 3
    assert C.advance(state_a, np.array([np.nan, 0, 0]), lower, upper, pieces, TIPS, WORK, holes, params,
                     np.zeros(C.N_NOISE), out_a)[0] == -1


# -- physics ---------------------------------------------------------------------------------
def quiet(**fields):
    """A noise-free world (to check the force model exactly)."""
    zero = dict(force_noise=0.0, torque_noise=0.0, force_bias=0.0, torque_bias=0.0, velocity_noise=0.0,
                angular_noise=0.0)
    return env_registry.make("search", **{**zero, **fields})


def test_pressing_on_the_wall_holds_three_newtons_after_a_ramp():
    env = quiet(start=(0.02, 0.2, 0.1), termination="budget")
    env.reset()
    forces = []
    for _ in range(100):
        ts = env.step(np.array([-0.05, 0.0, 0.0]))
        forces.append(ts.observation["wrench"][0])
    forces = np.array(forces)
    first = int(np.argmax(forces > 0))
    assert 0 < forces[first] < 2.0  # impact: the force rises over a few steps
    assert np.all(np.diff(forces[first:]) >= -1e-12)
    assert forces[-1] == pytest.approx(3.0, abs=1e-3)
    assert ts.observation["feature"] == 1
    assert ts.observation["true_position"][0] == pytest.approx(0.0, abs=1e-8)
    # lifting off removes the force
    ts = env.step(np.array([0.05, 0.0, 0.0]))
    assert ts.observation["feature"] == 0 and ts.observation["wrench"][0] < 1.0


def test_sliding_into_the_socket_side_gives_an_edge_and_friction():
    env = quiet(start=(0.0005, 0.1, 0.0), termination="search")
    env.reset()
    ts = env.step(np.array([-0.01, -0.02, 0.0]))
    assert ts.observation["wrench"][1] > 0  # friction against sliding toward −y
    assert ts.observation["wrench"][1] < 0.2 * 3.0 + 1e-9
    while not ts.last():
        ts = env.step(np.array([-0.01, -0.02, 0.0]))
    # the search phase ends at the socket's +y side face (socket A: 0.0425 + the 0.01 tip)
    assert ts.discount == 0.0 and ts.reward == 0.0
    assert ts.observation["socket_edge"]
    assert ts.observation["true_position"][1] == pytest.approx(0.0425 + 0.010, abs=2e-3)
    # keep pushing in a budget world: the edge reaction grows with the pushing speed and saturates
    env = quiet(start=(0.0, 0.0525 + 1e-9, 0.0), termination="budget")
    readings = {}
    for speed in (0.002, 0.01, 0.05, 0.2):
        env.reset()
        for _ in range(40):
            ts = env.step(np.array([-0.01, -speed, 0.0]))
        readings[speed] = ts.observation["wrench"][1]
        assert ts.observation["true_position"][1] == pytest.approx(0.0525, abs=1e-6)
    values = [readings[s] for s in sorted(readings)]
    assert all(b > a for a, b in zip(values, values[1:]))
    assert values[-1] < 5.0 + 1e-9
    assert ts.observation["feature"] == feature_from_wrench(ts.observation["wrench"]) == 1 | 4  # surface + edge −y


def test_connection_terminates_with_the_reward():
    world = World.default("C")
    above = np.array([world.socket_face_x + 0.02, 0.001, -0.001])
    env = quiet(socket="C", start=tuple(above), termination="connect")
    ts = env.reset()
    assert not ts.observation["connected"]
    while not ts.last():
        ts = env.step(np.array([-0.02, 0.0, 0.0]))
    assert ts.observation["connected"] and ts.reward == 100.0 and ts.discount == 0.0
    assert world.is_connected(ts.observation["true_position"])


def test_budget_truncates_and_step_after_last_resets():
    env = env_registry.make("search", termination="budget", max_steps=5, seed=3)
    ts = env.reset()
    for _ in range(5):
        ts = env.step(np.zeros(3))
    assert ts.last() and ts.discount == 1.0
    assert env.step(np.zeros(3)).first()


def test_measured_velocity_tracks_the_displacement():
    env = env_registry.make("search", termination="budget", seed=4, start=(0.3, 0.0, 0.1))
    ts = env.reset()
    positions, velocities = [ts.observation["true_position"]], []
    for _ in range(400):
        ts = env.step(np.array([-0.1, 0.02, -0.01]))
        positions.append(ts.observation["true_position"])
        velocities.append(ts.observation["velocity"])
    truth = np.diff(positions, axis=0) / 0.01
    error = np.array(velocities) - truth
    assert 0.001 < error.std() < 0.004  # mm/s-level tracking noise
    assert abs(error.mean()) < 5e-4


def test_random_walk_never_enters_a_solid():
    for socket in "ABC":
        env = env_registry.make("search", socket=socket, termination="budget", seed=7, start=(0.06, 0.02, 0.03))
        env.reset()
        rng = np.random.default_rng(8)
        positions = []
        for _ in range(1500):
            ts = env.step(rng.normal([-0.03, 0.0, 0.0], 0.1))
            positions.append(ts.observation["true_position"])
        assert np.all(env.world.is_free(np.array(positions)))


# -- conformance -----------------------------------------------------------------------------
CONFIGS = [dict(), dict(socket="B", termination="connect"), dict(socket="C", start=None, socket_position=(0.2, -0.1))]


def rollout(env, steps, seed=0):
    rng = np.random.default_rng(seed)
    out = [env.reset()]
    for _ in range(steps):
        out.append(env.step(rng.normal([-0.15, 0.0, -0.02], 0.05)))
        if out[-1].last():
            break
    return out


@pytest.mark.parametrize("options", CONFIGS)
def test_conformance_determinism_specs_and_no_mutation(options):
    assert "search" in env_registry.names()
    a = rollout(env_registry.make("search", seed=11, **options), 400)
    b = rollout(env_registry.make("search", seed=11, **options), 400)
    c = rollout(env_registry.make("search", seed=12, **options), 400)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.step_type == y.step_type and x.reward == y.reward and x.discount == y.discount
        for key in OBSERVATION_KEYS:
            np.testing.assert_array_equal(x.observation[key], y.observation[key])
    assert not np.array_equal(a[-1].observation["wrench"], c[min(len(c), len(a)) - 1].observation["wrench"])
    env = env_registry.make("search", seed=11, **options)
    spec = env.observation_spec()
    assert set(spec) == set(OBSERVATION_KEYS)
    ts = env.reset()
    for _ in range(3):
        for key, s in spec.items():
            value = np.asarray(ts.observation[key])
            assert value.shape == s.shape, key
        assert 0 <= ts.observation["feature"] <= 31
        action = np.array([-0.1, 0.01, 0.0, 0.1, 0.0, 0.0])
        kept = action.copy()
        ts = env.step(action)
        np.testing.assert_array_equal(action, kept)
    # returned arrays are snapshots, not views of the environment's buffers
    first = ts.observation["wrench"].copy()
    env.step(np.array([-0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(ts.observation["wrench"], first)
    assert env.action_spec().shape == (3,)


@pytest.mark.parametrize("action, message", [
    (np.array([np.nan, 0.0, 0.0]), "finite"),
    (np.array([0.0, np.inf, 0.0]), "finite"),
    (np.zeros(4), "shape"),
    (np.zeros((3, 1)), "shape"),
    (np.array([0, 0, 0, np.nan, 0, 0]), "finite"),
    ("fast", "action"),
])
def test_bad_actions_are_refused(action, message):
    env = env_registry.make("search")
    env.reset()
    before = env._state.copy()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env._state, before)


@pytest.mark.parametrize("options, message", [
    (dict(socket="D"), "socket"),
    (dict(termination="forever"), "termination"),
    (dict(max_steps=0), "max_steps"),
    (dict(dt=-0.01), "dt"),
    (dict(start=(0.005, 0.0, 0.0)), "start"),  # inside socket A
    (dict(start=(np.nan, 0.0, 0.0)), "start"),
    (dict(socket_position=(0.39, 0.0)), "socket_position"),
    (dict(velocity_noise=-1.0), "velocity_noise"),
    (dict(colour="red"), "unknown"),
])
def test_bad_configs_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        env_registry.make("search", **options)


def test_unknown_env_name_and_config_round_trip():
    with pytest.raises(ValueError, match="unknown environment"):
        env_registry.make("no-such-world")
    config = SearchConfig(socket="B", socket_position=(0.1, -0.05), start=None, termination="connect")
    assert SearchConfig.from_json(config.to_json()) == config
    assert config.world == World.default("B").with_socket_at(0.1, -0.05)
    with pytest.raises(ValueError, match="start"):
        env_registry.make("search").reset(start=np.array([-0.005, 0.1, -0.01]))  # inside the wall
    assert isinstance(env_registry.make("search"), dm_env.Environment)


def test_workspace_bound_on_the_wall_plane_does_not_let_the_plug_under_the_socket():
    # With the workspace's x bound on the wall's front plane, a plug pressed on the wall stays 1 nm in
    # front of it, so the socket (whose back face lies on that plane) still blocks it.
    for workspace in (((0.0, -0.7, -0.5), (0.8, 0.7, 0.5)), None):
        options = {} if workspace is None else {"workspace": workspace}
        env = env_registry.make("search", termination="budget", start=(0.0014, 0.0068, 0.05), **options)
        env.reset()
        env.step(np.array([-0.16, -0.02, -0.023]))
        for _ in range(300):
            ts = env.step(np.array([-0.02, 0.0, -0.05]))
        position = ts.observation["true_position"]
        assert position[2] == pytest.approx(0.0425, abs=1e-6)  # resting on the socket's top face
        assert env.world.is_free(position) and env.world.socket_contact(position)


# -- per-step fast paths (bit-identical to the code they replaced) ------------------------------
def _twin_envs(seed=3):
    config = SearchConfig(start=(0.02, 0.05, 0.1), termination="budget", max_steps=400)
    return SearchEnv(config, seed=seed), SearchEnv(config, seed=seed)


def test_step_of_any_action_form_is_the_ndarray_step():
    a, b = _twin_envs()
    a.reset(), b.reset()
    rng = np.random.default_rng(8)
    for i in range(399):
        action = rng.normal([-0.02, 0.0, 0.0], 0.03)
        forms = [action.tolist(), tuple(action.tolist()), np.concatenate([action, np.zeros(3)]),
                 action.astype(np.float32).astype(np.float64), np.stack([action, action])[1]]
        other = forms[i % len(forms)]
        sa, sb = a.step(np.asarray(other, dtype=float)[:3].copy()), b.step(other)
        assert sa.step_type == sb.step_type and sa.reward == sb.reward and sa.discount == sb.discount
        for key in OBSERVATION_KEYS:
            assert np.array_equal(sa.observation[key], sb.observation[key]), key
    with pytest.raises(ValueError, match="finite"):
        a.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        a.step(np.zeros(4))


def test_mid_steps_are_dm_env_transitions():
    env, _ = _twin_envs()
    env.reset()
    step = env.step(np.array([-0.01, 0.0, 0.0]))
    want = dm_env.transition(step.reward, step.observation)
    assert type(step) is type(want) and step.step_type is want.step_type
    assert (step.reward, step.discount) == (want.reward, want.discount) and type(step.discount) is float


def test_float_norm_of_a_step_is_np_linalg_norm():
    """search_rollout sums math.sqrt(dx² + dy² + dz²) for np.linalg.norm(position - last): equal floats."""
    import math

    rng = np.random.default_rng(9)
    deltas = [rng.standard_normal((20_000, 3)) * scale for scale in (1e-9, 1e-5, 5e-4, 1e-2, 1.0, 1e3)]
    deltas.append(np.where(rng.random((20_000, 3)) < 0.4, 0.0, rng.standard_normal((20_000, 3)) * 1e-3))
    for d in np.concatenate(deltas):
        x, y, z = d.tolist()
        assert math.sqrt(x * x + y * y + z * z) == float(np.linalg.norm(d))


def test_search_rollout_distance_is_the_sum_of_norms():
    from pbdpomdp.policy import registry as policy_registry
    from pbdpomdp.studies.common.search import Condition, RolloutSettings, search_rollout

    condition = Condition("near", (0.02, 0.15, 0.1), (0.0, 0.1, 0.05), (0.05, 0.2, 0.15))
    result = search_rollout({"policy": policy_registry.make("greedy"), "condition": condition, "settings": RolloutSettings(max_steps=600), "record": True},
                            np.random.default_rng(2))
    positions = result["recording"]["true_position"]
    distance, first_contact = 0.0, None
    for last, position, feature in zip(positions[:-1], positions[1:], result["recording"]["feature"][1:]):
        distance += float(np.linalg.norm(position - last))
        if first_contact is None and int(feature) & 1:
            first_contact = position.tolist()
    assert result["distance"] == distance and result["steps"] == len(positions) - 1
    assert result["first_contact"] == first_contact is not None
