"""The connection study (§4.6.5): settings and their JSON, the study's filter, one robot rollout and one
teacher's trial on the robot's sensor, the insertion switch, distances from the first socket contact,
unstable runs left out, findings and their verdicts, and a tiny end-to-end run with stand-in policies.

The components the study builds on are tested in their layers: the filter's world in
tests/test_pin_world.py, its entropy in tests/estimation/test_coarse.py, the orientation hold and the
felt feature in tests/envs/kuka/test_orientation.py and test_features.py."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from pbdpomdp.estimation import CoarseEntropyFilter, PointMassFilter
from pbdpomdp.pin_world import PinWorld
from pbdpomdp.policy.baselines import GreedyPolicy
from pbdpomdp.policy.base import BasePolicy
from pbdpomdp.policy.control import ControllerConfig
from pbdpomdp.studies import connection as C
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.connection.settings import STUDY_CONTROLLER
from pbdpomdp.world import HOLE_RADIUS, Box, ContactFeature, World

SHORT = C.ConnectionSettings(time_limit=2.5, teacher_time_limit=2.0, settle_time=0.5)


class TowardSocketSide(BasePolicy):
    """Slide along the wall toward +y (into socket A's right side from the study's start)."""

    def _direction(self, b, current):
        return np.array([-0.2, 1.0, 0.0]) / math.hypot(0.2, 1.0)


class IntoTheWall(BasePolicy):
    """Press straight on (−x)."""

    def _direction(self, b, current):
        return np.array([-1.0, 0.0, 0.0])


class FixedOmega:
    """A stand-in wrench policy: always the same angular velocity."""

    def __init__(self, omega):
        self.omega = np.asarray(omega, dtype=float)
        self.calls = 0

    def sample(self, wrench, rng):
        self.calls += 1
        return self.omega.copy()


# -- settings and config -----------------------------------------------------------------------------
def test_setup_is_right_of_the_socket_with_the_belief_spread_along_z():
    s = C.ConnectionSettings()
    for socket in C.SOCKETS:
        world = World.default(socket)
        start = s.start(world)
        prior = s.prior(world)
        assert prior.contains(start[None, :])[0]
        assert 0 < start[0] < 0.01  # just in front of the wall
        right_side = min(b.lower[1] for b in world.socket_boxes)
        gap = right_side - (start[1] + 0.010)  # the plug's +y pin to the socket's right (−y) side
        assert 0.02 <= gap <= 0.04
        size = prior.upper - prior.lower
        assert size[0] <= 0.01 and size[1] <= 0.02 and size[2] >= 0.1  # narrow in x, y; spread in z
        assert prior.lower[2] < world.socket_position[2] - 0.04 and prior.upper[2] > world.socket_position[2] + 0.04
        grid = s.grid(world)
        assert np.all(grid.lower <= prior.lower) and np.all(grid.upper >= prior.upper)
    # the same start relative to the socket for the three sockets
    assert len({tuple(s.start(World.default(k)) - World.default(k).socket_position) for k in C.SOCKETS}) == 1


@pytest.mark.parametrize("options, match", [
    ({"settle_time": 45.0}, "settle_time"),
    ({"controller": {"min_speed": 0.004}}, "controller"),
    ({"filter_recover_threshold": -1.0}, "filter_recover_threshold"),
    ({"stall_time": 0.0}, "stall_time"),
    ({"grid_resolution": 0.007}, "whole number"),
    ({"start_offset": (0.001, -0.075, 0.0)}, "in front of the wall"),
    ({"prior_z": (0.05, -0.05)}, "prior_z"),
    ({"filter_miss": 1.5}, "filter_miss"),
    ({"physics_timestep": 0.01}, "physics_timestep"),
    ({"path_stride": 0}, "path_stride"),
    ({"time_limit": float("nan")}, "time_limit"),
    ({"pin_tip": "pointed"}, "pin_tip"),
    ({"spiral_pitch": 0.0}, "spiral_pitch"),
    ({"edge_persistence": 0}, "edge_persistence"),
    ({"felt_friction": 1.5}, "felt_friction"),
    ({"teacher_beside_socket": 1}, "teacher_beside_socket"),
    ({"orientation": "tilted"}, "orientation"),
    ({"orientation": None}, "orientation"),
    ({"max_tilt": 0.0}, "max_tilt"),
    ({"max_tilt": 2.0}, "max_tilt"),
])
def test_bad_settings_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        C.ConnectionSettings(**options)


@pytest.mark.parametrize("options, match", [
    ({"sockets": ("A", "D")}, "sockets"),
    ({"sockets": ()}, "sockets"),
    ({"policies": ("GMM", "Random")}, "policies"),
    ({"teachers": (0,)}, "teachers"),
    ({"teacher_trials": -1}, "teacher_trials"),
    ({"runs": 0}, "runs"),
    ({"connection": {"time_limit": 3}}, "connection"),
])
def test_bad_config_is_refused(options, match):
    with pytest.raises(ValueError, match=match):
        C.Config(**options)


def test_config_defaults_quick_scaled_and_json():
    config = C.Config()
    assert config.runs == 25 and config.sockets == ("A", "B", "C")
    assert config.policies == ("GMM", "Q-EM", "Greedy", "Spiral")
    quick = C.Config.quick()
    assert quick.runs == 1 and quick.connection.time_limit < config.connection.time_limit
    scaled = config.scaled(0.2)
    assert scaled.runs == 5 and scaled.teacher_trials == 1 and scaled.sockets == config.sockets
    assert C.Config(teacher_trials=0).scaled(3).teacher_trials == 0
    with pytest.raises(ValueError, match="factor"):
        config.scaled(0)
    data = json.loads(json.dumps(config.to_json()))
    assert data["connection"]["start_offset"] == list(config.connection.start_offset)
    assert data["connection"]["controller"] == dataclasses.asdict(STUDY_CONTROLLER)
    assert C.Config.from_json(data) == config
    assert C.Config.from_json(json.loads(json.dumps(quick.to_json()))) == quick


def test_the_settings_hold_the_studys_controller():
    s = C.ConnectionSettings()
    assert s.controller is STUDY_CONTROLLER
    assert s.search_controller().config == ControllerConfig(
        min_speed=0.005, max_speed=0.01, speed_gain=0.1, force_limit=8.0, over_limit="comply",
        modulation="tangential", tangent_floor=0.3, lift_priority=True)
    slower = C.ConnectionSettings(controller=dataclasses.replace(STUDY_CONTROLLER, max_speed=0.008))
    assert slower.search_controller().config.max_speed == 0.008


def test_results_json_of_earlier_versions_reads_back():
    """Before the settings held a ControllerConfig its fields stood in the settings, one by one."""
    data = json.loads(json.dumps(C.Config().to_json()))
    flat = dict(data["connection"])
    del flat["controller"]
    flat.update(min_speed=0.004, max_speed=0.01, speed_gain=0.1, force_limit=8.0, over_limit="comply",
                modulation="edges", tangent_floor=0.3, lift_priority=False)
    config = C.Config.from_json({**data, "connection": flat})
    assert config.connection.controller == dataclasses.replace(STUDY_CONTROLLER, min_speed=0.004, modulation="edges",
                                                               lift_priority=False)
    assert dataclasses.replace(config, connection=C.ConnectionSettings()) == C.Config()
    assert config.connection.orientation == "pi_theta2"  # the field was there
    del flat["orientation"], flat["max_tilt"]  # before the orientation ablation: π_θ2 ran unbounded
    assert C.Config.from_json({**data, "connection": flat}).connection.orientation == "unbounded"
    with pytest.raises(ValueError, match="both"):
        C.ConnectionSettings.from_json({**data["connection"], "min_speed": 0.004})


def test_the_cli_knows_the_study():
    from pbdpomdp.studies import registry

    assert registry.get("connection").module is C
    config = registry.get("connection").config(quick=False, runs=0.4)
    assert config.runs == 10


# -- distance, orientation, insertion ------------------------------------------------------------------
class _Env:
    failed = False
    failure_reason = None


def _obs(position, edge=False, t=0.0, connected=False):
    return {"true_position": np.asarray(position, dtype=float), "socket_edge": edge, "time": t,
            "connected": connected}


def test_distance_counts_from_the_first_socket_contact_until_the_end():
    track = C._Track(_obs([0.0, 0.0, 0.0]), stride=2)
    track.update(_obs([0.0, 0.03, 0.0], t=0.01))  # before the edge: not counted
    track.update(_obs([0.0, 0.04, 0.0], edge=True, t=0.02))
    track.update(_obs([0.0, 0.04, 0.01], edge=False, t=0.03))  # contact lost again: still counted
    track.update(_obs([0.0, 0.05, 0.01], edge=True, t=0.04, connected=True))
    out = track.result(_Env(), _obs([0.0, 0.05, 0.01], True, 0.04, True))
    assert out["distance"] == pytest.approx(0.02)
    assert out["connected"] and out["edge"] and out["edge_time"] == pytest.approx(0.02)
    assert out["path"][0] == [0.0, 0.0, 0.0] and out["path"][-1] == [0.0, 0.05, 0.01]
    never = C._Track(_obs([0.0, 0.0, 0.0]), stride=1)
    never.update(_obs([0.0, 0.01, 0.0], t=0.01))
    result = never.result(_Env(), _obs([0.0, 0.01, 0.0], False, 0.01))
    assert result["distance"] is None and not result["edge"] and not result["connected"]


def test_pi_theta2_acts_only_where_the_pins_are_engaged_or_about_to_be():
    s = C.ConnectionSettings()
    assert s.insertion_radius == HOLE_RADIUS and s.orientation == "pi_theta2" and s.max_tilt == pytest.approx(
        math.radians(3.0))
    world = World.default("C")
    face = world.socket_face_x - world.socket_position[0]
    surface = int(ContactFeature.SURFACE)
    assert C._inserting(s, world, np.array([face, 0.001, -0.001, -12.0]), surface)  # a central cell
    assert C._inserting(s, world, np.array([face - 0.003, 0.0, 0.0, -12.0]), surface)  # in the holes' mouth
    assert C._inserting(s, world, np.array([face, 0.0, 0.0, -5.0]), surface | int(ContactFeature.EDGE_POS_Y))
    assert not C._inserting(s, world, np.array([face, 0.001, -0.001, -12.0]), 0)  # not pressing
    assert not C._inserting(s, world, np.array([face, 0.001, 0.003, -12.0]), surface)  # the next ring of cells
    assert not C._inserting(s, world, np.array([face, 0.005, -0.004, -12.0]), surface)  # within the old 15 mm
    assert C._inserting(dataclasses.replace(s, insertion_radius=0.015), world,
                        np.array([face, 0.005, -0.004, -12.0]), surface)
    assert not C._inserting(s, world, np.array([0.0, 0.0, 0.0, -12.0]), surface)  # on the wall, not the face


# -- rollouts on the robot ------------------------------------------------------------------------------
def test_robot_rollout_is_seeded_and_measures_from_the_socket_edge():
    settings = C.ConnectionSettings(time_limit=5.5, settle_time=0.5, path_stride=5)
    turn = FixedOmega([0.0, 1.0, 0.0])  # would tilt the plug at 1 rad/s wherever it is sampled
    params = {"socket": "A", "settings": settings, "policy": TowardSocketSide(), "wrench_policy": turn}
    out = C.robot_rollout(params, np.random.default_rng(3))
    json.dumps(out)
    assert not out["failed"] and not out["connected"]
    assert turn.calls == 0 and out["insertion_steps"] == 0  # pressed on the wall and the side: not engaged
    assert out["max_tilt"] < math.radians(1.0)
    assert out["edge"] and 0.5 < out["edge_time"] < 5.5
    path = np.array(out["path"])
    np.testing.assert_allclose(path[0], settings.start(World.default("A")), atol=1e-3)
    total = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    assert 0.0 <= out["distance"] < total  # the approach before the edge is not counted
    assert out["edge_position"][1] < -0.045  # met the socket's right side
    again = C.robot_rollout(params, np.random.default_rng(3))
    assert again["distance"] == out["distance"] and again["path"] == out["path"]


@pytest.mark.parametrize("orientation", ["pi_theta2", "unbounded", "held"])
def test_the_orientation_ablation_bounds_frees_or_holds_the_plugs_tilt(orientation, monkeypatch):
    """π_θ2 asked to turn at every step (the engagement rule forced on): the plug's tilt stays near the
    3° bound (the compliant plug lags and leans a little past its reference), runs away without the
    bound, and π_θ2 is not asked at all when the orientation is held."""
    from pbdpomdp.studies.connection import rollouts

    monkeypatch.setattr(rollouts, "_inserting", lambda settings, world, belief, feature: True)
    settings = C.ConnectionSettings(time_limit=2.5, settle_time=0.5, orientation=orientation)
    turn = FixedOmega([0.0, 0.4, 0.4])
    out = C.robot_rollout({"socket": "A", "policy": IntoTheWall(), "wrench_policy": turn, "settings": settings},
                          np.random.default_rng(3))
    assert not out["failed"]
    tilt = math.degrees(out["max_tilt"])
    if orientation == "pi_theta2":
        assert out["insertion_steps"] == turn.calls == 250 and 2.5 < tilt < 4.0
    elif orientation == "unbounded":
        assert out["insertion_steps"] == turn.calls == 250 and tilt > 30.0
    else:
        assert out["insertion_steps"] == turn.calls == 0 and tilt < 0.5


def test_teacher_trial_on_the_robots_sensor_records_contact_samples():
    out = C.teacher_rollout({"teacher": 6, "trial": 0, "socket": "A", "settings": SHORT, "record": True},
                            np.random.default_rng(1))
    json.dumps(out)
    assert out["teacher"] == 6 and out["group"] == "B" and out["trial"] == 1 and not out["failed"]
    rows = np.array(out["samples"]).reshape(-1, 14)
    assert np.all(np.linalg.norm(rows[:, 7:10], axis=1) >= 1.0)  # only samples in contact
    assert np.all(np.diff(rows[:, 0]) > 0)


def test_pi_theta2_is_learned_from_contact_samples_and_skipped_without_them():
    rng = np.random.default_rng(0)
    n = 400
    wrench = np.column_stack([rng.normal(3.0, 0.3, n), rng.normal(0, 1, n), rng.normal(0, 1, n),
                              rng.normal(0, 0.01, (n, 3))])
    omega = np.column_stack([0.05 * wrench[:, 1], -0.05 * wrench[:, 2], rng.normal(0, 0.01, n)])
    rows = np.column_stack([0.01 * np.arange(n), np.zeros((n, 3)), omega, wrench, np.ones(n)])
    record = {"teacher": 1, "group": "A", "trial": 1, "connected": False, "samples": rows.tolist()}
    settings = C.ConnectionSettings(wrench_components=2)
    policy = C.learn_pi_theta2([record], settings, seed=0)
    assert policy.metadata["n_samples"] == n
    expected = policy.expected(np.array([3.0, 2.0, -2.0, 0, 0, 0]))
    assert expected[0] == pytest.approx(0.1, abs=0.03) and expected[1] == pytest.approx(0.1, abs=0.03)
    assert C.learn_pi_theta2([{**record, "samples": rows[:5].tolist()}], settings, seed=0) is None


# -- grouping, table, findings ----------------------------------------------------------------------------
def _records(distances, connected=True, **extra):
    return [{"distance": float(d), "connected": connected, "success": connected, "failed": False, **extra}
            for d in distances]


def test_unstable_runs_are_left_out_and_counted():
    ok = _records([0.1])[0]
    results = {("connection", "A", "Greedy", "0000"): ok,
               ("connection", "A", "Greedy", "0001"): {**ok, "failed": True, "failure": "runaway"},
               ("connection", "A", "GMM", "0000"): {**ok, "connected": False, "distance": 0.5}}
    grouped, unstable = C._group(results, ["GMM", "Greedy"])
    assert len(grouped["A"]["Greedy"]) == 1 and unstable["A"] == {"GMM": 0, "Greedy": 1}
    res = C.ConnectionResults("connection", "t", C.Config(runs=2), grouped, [], extra={"unstable": unstable})
    rows = {r["policy"]: r for r in res.table()}
    assert rows["Greedy"]["n"] == 1 and rows["Greedy"]["unstable"] == 1 and rows["Greedy"]["success"] == 1.0
    assert rows["GMM"]["connected"] == 0 and rows["GMM"]["median"] is None  # no distance without connection
    assert "Unstable simulations, left out: 1" in res.summary_markdown()


def test_findings_verdicts():
    rng = np.random.default_rng(0)
    small, large = rng.uniform(0.05, 0.10, 25), rng.uniform(0.30, 0.40, 25)
    grouped = {
        "A": {"Human": _records(large + 0.5), "GMM": _records(large), "Q-EM": _records(small),
              "Greedy": _records(rng.uniform(0.0, 0.2, 25)), "Spiral": _records(large)},
        "B": {"GMM": _records(large), "Q-EM": _records(large), "Greedy": _records(small), "Spiral": _records(large)},
        "C": {"GMM": _records(large), "Q-EM": _records(small), "Greedy": _records(small + 0.1),
              "Human": _records(small, connected=False)},
    }
    found = {f.claim: f for f in C.findings(grouped)}
    assert found["Socket A: Greedy travels less than GMM"].verdict == "reproduced"
    assert found["Socket A: Q-EM travels less than GMM"].verdict == "reproduced"
    assert found["Socket A: Q-EM's distances vary less than Greedy's"].verdict == "reproduced"
    assert found["Socket B: Greedy travels the least"].verdict == "reproduced"
    assert found["Socket C: GMM travels less than Greedy"].verdict == "not reproduced"
    assert found["Socket C: Q-EM travels less than Greedy"].verdict == "reproduced"
    assert found["Socket A: every policy travels less than the (simulated) humans"].verdict == "reproduced"
    # no human connected, each stopped after 0.05-0.10 m: censored there, which says little against the
    # policies' 0.3-0.4 m (GMM); the direction holds, not significantly
    humans_c = found["Socket C: every policy travels less than the (simulated) humans"]
    assert humans_c.verdict in ("partly", "not reproduced") and "Human 0/25" in humans_c.detail
    grouped["B"]["Greedy"] = _records(large + 0.1)
    assert {f.claim: f for f in C.findings(grouped)}["Socket B: Greedy travels the least"].verdict == "not reproduced"


def test_a_policy_that_never_connects_is_tested_with_its_distances_censored():
    rng = np.random.default_rng(1)
    connected = _records(rng.uniform(0.08, 0.14, 25))
    # GMM never connects: each of its runs travelled 0.2-0.3 m from the socket's edge in 45 s
    grouped = {"C": {"GMM": _records(rng.uniform(0.2, 0.3, 25), connected=False), "Greedy": connected,
                     "Q-EM": _records(rng.uniform(0.2, 0.3, 25), connected=False)}}
    found = {f.claim: f for f in C.findings(grouped)}
    gmm = found["Socket C: GMM travels less than Greedy"]
    assert gmm.verdict == "not reproduced" and gmm.p_value > 0.99 and "Gehan" in gmm.detail
    # one that fails early, after 1-2 cm, is no evidence either way: its distances are lower bounds
    grouped["C"]["GMM"] = _records(rng.uniform(0.01, 0.02, 25), connected=False)
    assert {f.claim: f for f in C.findings(grouped)}["Socket C: GMM travels less than Greedy"].verdict != "reproduced"
    # nothing connected in either group: not tested
    grouped["C"]["Greedy"] = _records(rng.uniform(0.2, 0.3, 25), connected=False)
    nothing = {f.claim: f for f in C.findings(grouped)}["Socket C: Q-EM travels less than Greedy"]
    assert nothing.verdict == "not tested" and "Q-EM 0, Greedy 0" in nothing.detail


# -- the whole study, tiny ----------------------------------------------------------------------------------
def test_tiny_study_end_to_end(tmp_path):
    config = C.Config(runs=1, sockets=("A", "C"), policies=("GMM", "Greedy"), teachers=(1,), teacher_trials=1,
                      connection=SHORT)
    progress = []
    runner = Runner(store=tmp_path / "rollouts", progress=lambda done, total: progress.append((done, total)))
    wrench = FixedOmega([0.0, 0.0, 0.01])
    results = C.run(config, runner=runner, learned={"GMM": GreedyPolicy(), "wrench": wrench})
    assert set(results.grouped) == {"A", "C"}
    assert list(results.grouped["A"]) == ["Human", "GMM", "Greedy"]
    rows = results.table()
    assert len(rows) == 6 and all(r["n"] == 1 for r in rows)
    assert all((r["tilt_max"] is None) == (r["policy"] == "Human") for r in rows)  # measured on the robot
    assert progress[-1] == (4 + 2, 4 + 2) or progress[-1][0] == progress[-1][1]
    assert all(total == 6 for _, total in progress)
    files = results.save(tmp_path / "out")
    names = {p.name for p in files}
    assert {"results.json", "report.md", "connection_paths_A.png"} <= names
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert data["study"] == "connection" and "unstable" in data and "timings_s" in data
    assert "samples" not in json.dumps(data["rollouts"])
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Socket A: Greedy travels less than GMM" in report
    assert "orientation 'pi_theta2'" in report and "tilt_max" in report
    with pytest.raises(ValueError, match="Q-EM"):
        C.run(C.Config(policies=("Q-EM",), teacher_trials=0), learned={"GMM": GreedyPolicy()})
    with pytest.raises(ValueError, match="connection Config"):
        C.run(object())


# -- the controller's opt-in variants the study uses ------------------------------------------------------
def _controller(**options):
    from pbdpomdp.policy.control import ControllerConfig, SearchController

    return SearchController(ControllerConfig(**options))


SURFACE_EDGE = int(ContactFeature.SURFACE | ContactFeature.EDGE_POS_Y)


def test_tangential_modulation_lifts_without_turning_the_press_into_the_edge():
    direction = np.array([-0.6, 0.8, 0.0])
    wrench = np.array([3.0, -5.0, 0.0, 0.0, 0.0, 0.0])  # pressed on the wall, an edge on +y pushes back
    far = np.array([0.0, 0.3, 0.0])
    whole = _controller().command(direction, wrench, SURFACE_EDGE, far)
    assert whole[1] > 0.005  # Eq. 4.5.4 on the whole direction turns its -x part into the edge (+y)
    tangential = _controller(modulation="tangential").command(direction, wrench, SURFACE_EDGE, far)
    assert tangential[0] == pytest.approx(0.01 * 0.8)  # the tangential part is turned into a lift
    assert abs(tangential[1]) < 1e-12
    free = _controller(modulation="tangential").command(direction, np.zeros(6), 0, far)
    np.testing.assert_allclose(free, 0.01 * direction)  # off contact the direction is followed


def test_compliance_above_the_force_limit_backs_off_along_the_force():
    wrench = np.array([3.0, -9.0, 0.0, 0.0, 0.0, 0.0])
    stop = _controller().command(np.array([0.0, 1.0, 0.0]), wrench, SURFACE_EDGE, np.array([0.0, 0.3, 0.0]))
    assert stop[1] == 0.0 and stop[2] == 0.0
    comply = _controller(over_limit="comply").command(np.array([0.0, 0.6, 0.8]), wrench, SURFACE_EDGE,
                                                      np.array([0.0, 0.3, 0.0]))
    assert comply[1] == pytest.approx(-0.01)  # back off along the force on the plug (-y) at nu
    assert comply[2] == pytest.approx(0.008)  # the part along the edge is kept


def test_tangent_floor_moves_at_nu_along_a_surface():
    direction = np.array([-0.95, math.sqrt(1 - 0.95**2), 0.0])
    plain = _controller(modulate=False).command(direction, np.r_[3.0, np.zeros(5)], 1, np.array([0.05, 0.0, 0.0]))
    floor = _controller(modulate=False, tangent_floor=0.3).command(direction, np.r_[3.0, np.zeros(5)], 1,
                                                                   np.array([0.05, 0.0, 0.0]))
    assert plain[1] == pytest.approx(0.005 * direction[1])
    assert floor[1] == pytest.approx(0.005)  # nu along the surface: the tangential part exceeds the floor
    near_normal = _controller(modulate=False, tangent_floor=0.3).command(
        np.array([-1.0, 0.03, 0.0]) / math.hypot(1.0, 0.03), np.r_[3.0, np.zeros(5)], 1, np.array([0.05, 0, 0]))
    assert near_normal[1] == pytest.approx(0.005 * 0.03 / math.hypot(1.0, 0.03) / 0.3)
    with pytest.raises(ValueError, match="tangent_floor"):
        _controller(tangent_floor=1.5)
    with pytest.raises(ValueError, match="over_limit"):
        _controller(over_limit="freeze")


def test_a_still_plug_ends_the_run_as_a_stalled_failure():
    settings = C.ConnectionSettings(time_limit=20.0, settle_time=0.5, stall_time=1.0)
    out = C.robot_rollout({"socket": "A", "policy": IntoTheWall(), "wrench_policy": None, "settings": settings},
                          np.random.default_rng(3))
    assert out["stalled"] and not out["connected"] and not out["failed"]
    assert out["time"] < 5.0


def test_learned_policies_are_read_from_the_cache_folder(tmp_path):
    from pbdpomdp.policy.control import GMMPolicy
    from pbdpomdp.policy.gmm import GaussianMixture

    config = C.Config(policies=("GMM", "Q-EM", "Greedy"), teacher_trials=0)
    assert C.cached_policies(tmp_path, config) is None
    model = GaussianMixture.from_parameters(np.array([1.0]), np.array([[-1.0, 0, 0, 0.1, 0, 0, -8.0]]),
                                            np.eye(7)[None] * 0.01)
    for path in C._policy_files(tmp_path, config).values():  # named by the learning settings
        GMMPolicy(model).save(path)
    policies = C.policies_for(config, cache=tmp_path)  # no learning: both read from the folder
    assert list(policies) == ["GMM", "Q-EM", "Greedy"]
    assert isinstance(policies["Q-EM"], GMMPolicy)
    np.testing.assert_allclose(policies["GMM"].model.means_, model.means_)


def test_lift_priority_keeps_the_regulation_from_cancelling_a_climb():
    direction = np.array([0.0, 1.0, 0.0])
    wrench = np.array([1.0, -5.0, 0.0, 0.0, 0.0, 0.0])  # the edge carries the load: F_x below 3 N
    base = dict(modulation="tangential")
    plain = _controller(**base).command(direction, wrench, SURFACE_EDGE, np.array([0.0, 0.3, 0.0]))
    assert plain[0] == pytest.approx(0.01 - 0.002 * 2.0)  # the regulation eats part of the lift
    lifted = _controller(lift_priority=True, **base).command(direction, wrench, SURFACE_EDGE,
                                                             np.array([0.0, 0.3, 0.0]))
    assert lifted[0] == pytest.approx(0.01)
    pressed = _controller(lift_priority=True, **base).command(np.array([-0.6, 0.8, 0.0]), np.r_[1.0, np.zeros(5)],
                                                              1, np.array([0.0, 0.3, 0.0]))
    assert pressed[0] == pytest.approx(-0.002 * 2.0)  # no lift: the force law as before


# -- the study's filter --------------------------------------------------------------------------------
def test_the_filter_reports_the_entropy_of_the_policies_training_grid_on_the_pins_world():
    settings = C.ConnectionSettings()
    world = World.default("A")
    filt = settings.filter(world)
    assert isinstance(filt, CoarseEntropyFilter) and isinstance(filt.filter, PointMassFilter)
    assert filt.extra_variance == pytest.approx((0.01**2 - settings.grid_resolution**2) / 12)
    assert isinstance(filt.world, PinWorld) and filt.world.pin_radius == 0.002 and filt.world.hole_capture
    assert filt.grid == settings.grid(world) and filt.likelihood.miss == 0.1 and filt.recover_threshold == 0.0
    plain = C.ConnectionSettings(policy_entropy_resolution=0.0, filter_pin_radius=0.0,
                                 filter_hole_capture=False).filter(world)
    assert isinstance(plain, PointMassFilter) and plain.world == world and not isinstance(plain.world, PinWorld)


def test_a_belief_resting_on_the_holes_moves_off_them_while_the_plug_keeps_reading_the_face():
    world = World.default("B")
    face, (sy, sz) = world.socket_face_x, world.socket_position[1:]
    filt = C.ConnectionSettings().filter(world)
    filt.reset(Box([face - 0.001, sy - 0.006, sz - 0.006], [face + 0.001, sy + 0.006, sz + 0.006]),
               np.random.default_rng(0))
    for _ in range(30):
        filt.predict(np.zeros(3), 0.01)
        filt.update(int(ContactFeature.SURFACE))
    b = filt.belief()
    assert np.hypot(b.map_position[1] - sy, b.map_position[2] - sz) > 0.0025


# -- the connection phase's physics and the teachers' perception on the hand-held plug ---------------------
def test_the_study_uses_domed_pins():
    assert C.ConnectionSettings().model_config().pin_tip == "round"
    assert C.ConnectionSettings(pin_tip="flat").model_config().pin_tip == "flat"


def test_the_connection_spiral_winds_at_the_holes_pitch_above_each_sockets_face():
    settings = C.ConnectionSettings()
    for socket in C.SOCKETS:
        world = World.default(socket)
        spiral = C.connection_spiral(socket, settings)
        assert spiral.pitch == settings.spiral_pitch == 0.003
        assert spiral.wall_tolerance == pytest.approx(world.socket_face_x - world.socket_position[0] + 0.005)
        spiral.reset(np.random.default_rng(0))
        # on the face, 1 cm from the believed holes: slide toward them (not down toward the socket frame's origin)
        b = np.array([world.socket_face_x - world.socket_position[0], -0.01, 0.0, -11.0])
        d = spiral.direction(b, np.zeros(3))
        assert d[1] > 0.9 and spiral.phase_ == "centre"
    config = C.Config(runs=1, sockets=("C",), policies=("Spiral", "Greedy"))
    tasks = C.robot_tasks(config, {"Spiral": object(), "Greedy": GreedyPolicy()}, None)
    assert tasks[0].params["policy"].pitch == 0.003 and isinstance(tasks[1].params["policy"], GreedyPolicy)


def test_a_teacher_told_it_starts_beside_the_socket_slides_to_it_and_connects():
    # teacher 3 on the hand-held plug from the study's start: with the study's perception and start it
    # slides along the wall into socket A's side, climbs, feels and connects; with the search protocol's
    # strategy and h(phi) read as is, it first heads for the wall's top edge and never connects
    params = {"teacher": 3, "trial": 0, "socket": "A", "record": False,
              "settings": C.ConnectionSettings(teacher_time_limit=20.0)}
    told = C.teacher_rollout(params, np.random.default_rng(np.random.SeedSequence([0, 5])))
    assert told["connected"] and told["edge"] and told["distance"] > 0.02
    untold = C.teacher_rollout({**params, "settings": C.ConnectionSettings(
        teacher_time_limit=20.0, teacher_beside_socket=False, edge_persistence=1, felt_friction=0.0)},
        np.random.default_rng(np.random.SeedSequence([0, 5])))
    assert not untold["connected"]
