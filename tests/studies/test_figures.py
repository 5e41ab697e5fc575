"""Tests of pbdpomdp.studies.common.figures: every figure writes a PNG of the requested size from small
synthetic inputs, the computations behind them (styles, ellipses, histograms, selections, GMR
fields) give the expected numbers, and bad input is a ValueError naming the argument."""
from __future__ import annotations

import logging
import struct
from pathlib import Path

import numpy as np
import pytest

from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.studies.common import figures as F
from pbdpomdp.studies.common.figures import vector_fields
from pbdpomdp.world import World

SIZE = (4.0, 3.0)
DPI = 40  # small images keep the suite fast


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG's IHDR chunk."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def assert_png(path: Path, written: Path, size=SIZE, dpi=DPI) -> None:
    assert written == path
    assert path.stat().st_size > 1000
    assert png_size(path) == (round(size[0] * dpi), round(size[1] * dpi))
    leftovers = [p.name for p in path.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == [], "a temporary file was left behind"


@pytest.fixture(scope="module")
def world() -> World:
    return World.default()


@pytest.fixture(scope="module")
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def _path(rng, start, end=(0.0, 0.0, 0.0), n=30) -> np.ndarray:
    p = np.linspace(start, end, n) + rng.normal(0, 0.003, (n, 3))
    p[:, 0] = np.clip(p[:, 0], 0.0, None)
    return p


@pytest.fixture(scope="module")
def paths(rng) -> dict[str, list[np.ndarray]]:
    return {"GMM": [_path(rng, [0.45, 0.1, 0.15]) for _ in range(3)],
            "Q-EM": [_path(rng, [0.45, -0.2, 0.1]) for _ in range(2)]}


@pytest.fixture(scope="module")
def policy_gmm() -> GaussianMixture:
    """A 2-component mixture over [xdot (3), x (3), H]: velocity = -position (toward the socket)."""
    rng = np.random.default_rng(0)
    position = np.column_stack([rng.uniform(0, 0.5, 400), rng.uniform(-0.4, 0.4, 400), rng.uniform(-0.2, 0.2, 400)])
    entropy = rng.normal(-6, 2, (400, 1))
    X = np.column_stack([-position + 0.01 * rng.normal(size=(400, 3)), position, entropy])
    return GaussianMixture(2).fit(X, rng=rng)


# ------------------------------------------------------------------------------------ styles
def test_policy_styles_fixed_colours_and_variants():
    styles = F.policy_styles(["GMM", "Q-EM", "Greedy", "Spiral", "Teachers", "Group B*", "GMM #7", "q_em #7",
                              "Random", "Q-Greedy"])
    assert styles["GMM"] == (F.POLICY_COLOURS["gmm"], 0)
    assert styles["Q-EM"] == (F.POLICY_COLOURS["qem"], 0)
    assert styles["Greedy"][0] == F.POLICY_COLOURS["greedy"]
    assert styles["Spiral"][0] == F.POLICY_COLOURS["spiral"]
    assert styles["Teachers"][0] == styles["Group B*"][0]  # teachers and groups share the grey
    assert styles["Group B*"][1] == 1
    assert styles["GMM #7"] == (F.POLICY_COLOURS["gmm"], 1)  # same colour, told apart by the variant
    assert styles["q_em #7"] == (F.POLICY_COLOURS["qem"], 1)
    others = {styles["Random"][0], styles["Q-Greedy"][0]}
    assert len(others) == 2 and not others & set(F.POLICY_COLOURS.values())


# ---------------------------------------------------------------------------------- box plots
def test_distance_boxplot_writes_png(tmp_path, rng):
    groups = {c: {"GMM": rng.gamma(2, 0.2, 12), "Q-EM": rng.gamma(2, 0.1, 12), "Greedy": rng.gamma(2, 0.3, 12)}
              for c in ("Center", "Left", "Right")}
    groups["Right"]["Teachers"] = np.array([])  # an empty entry leaves a gap
    out = tmp_path / "box.png"
    assert_png(out, F.distance_boxplot(groups, out, "Experiment 1", figsize=SIZE, dpi=DPI))


def test_distance_boxplot_default_size_grows_with_conditions(tmp_path, rng):
    one = F.distance_boxplot({"a": {"GMM": rng.random(5)}}, tmp_path / "one.png", "t", dpi=DPI)
    three = F.distance_boxplot({c: {"GMM": rng.random(5)} for c in "abc"}, tmp_path / "three.png", "t", dpi=DPI)
    assert png_size(three)[0] > png_size(one)[0]


@pytest.mark.parametrize("groups, match", [
    ({}, "groups"),
    ({"Center": [1.0, 2.0]}, "groups\\['Center'\\]"),
    ({"Center": {"GMM": [1.0, np.nan]}}, "NaN"),
    ({"Center": {"GMM": np.ones((2, 2))}}, "1-D"),
    ({"Center": {"GMM": []}}, "no value"),
])
def test_distance_boxplot_bad_input(tmp_path, groups, match):
    with pytest.raises(ValueError, match=match):
        F.distance_boxplot(groups, tmp_path / "x.png", "t")
    assert not (tmp_path / "x.png").exists()


def test_non_png_path_rejected(tmp_path, rng):
    with pytest.raises(ValueError, match="png"):
        F.distance_boxplot({"a": {"GMM": rng.random(5)}}, tmp_path / "x.pdf", "t")
    with pytest.raises(ValueError, match="figsize"):
        F.distance_boxplot({"a": {"GMM": rng.random(5)}}, tmp_path / "x.png", "t", figsize=(0, 3))
    with pytest.raises(ValueError, match="dpi"):
        F.distance_boxplot({"a": {"GMM": rng.random(5)}}, tmp_path / "x.png", "t", dpi=0)


def test_teacher_times(tmp_path, rng):
    table = {"Group A": rng.gamma(3, 3, 20), "Group A*": rng.gamma(3, 3, 20), "Group B": rng.gamma(3, 4, 20)}
    out = tmp_path / "sub" / "times.png"  # the parent is created
    assert_png(out, F.teacher_times(table, out, figsize=SIZE, dpi=DPI))
    with pytest.raises(ValueError, match="table"):
        F.teacher_times({}, tmp_path / "t.png")
    with pytest.raises(ValueError, match="Group A"):
        F.teacher_times({"Group A": [1.0, np.inf]}, tmp_path / "t.png")


# -------------------------------------------------------------------------------------- paths
def test_trajectories(tmp_path, paths, world):
    out = tmp_path / "traj.png"
    written = F.trajectories(paths, world, out, "Center", markers={"true start": [0.45, 0.0, 0.12]},
                             figsize=SIZE, dpi=DPI)
    assert_png(out, written)
    moved = world.with_socket_at(0.3, 0.12)
    assert_png(out, F.trajectories(paths, moved, out, "moved", start_region=None, figsize=SIZE, dpi=DPI))


@pytest.mark.parametrize("bad, match", [
    ({}, "paths"),
    ({"GMM": []}, "no path"),
    ({"GMM": np.zeros((5, 3))}, "list"),
    ({"GMM": [np.zeros((5, 2))]}, "paths\\['GMM'\\]\\[0\\]"),
    ({"GMM": [np.full((5, 3), np.nan)]}, "NaN"),
])
def test_trajectories_bad_paths(tmp_path, world, bad, match):
    with pytest.raises(ValueError, match=match):
        F.trajectories(bad, world, tmp_path / "t.png", "t")


def test_trajectories_bad_world_and_region(tmp_path, paths, world):
    with pytest.raises(ValueError, match="world"):
        F.trajectories(paths, "wall", tmp_path / "t.png", "t")
    with pytest.raises(ValueError, match="start_region"):
        F.trajectories(paths, world, tmp_path / "t.png", "t", start_region=([0, 0, 0], [-1, 1, 1]))


def test_visit_histogram_counts_fractions(world):
    still = np.tile([0.0, 0.105, -0.051], (8, 1))  # 8 samples in the cell y in [0.1, 0.12), z in [-0.06, -0.04)
    away = np.tile([0.3, -0.2, 0.1], (2, 1))  # off the wall
    fraction, y_edges, z_edges = F.visit_histogram([still, away], world, cell=0.02)
    assert fraction.shape == (40, 20) and len(y_edges) == 41 and len(z_edges) == 21
    assert fraction.sum() == pytest.approx(1.0)
    i, j = np.searchsorted(y_edges, 0.105) - 1, np.searchsorted(z_edges, -0.051) - 1
    assert fraction[i, j] == pytest.approx(0.8)
    near, _, _ = F.visit_histogram([still, away], world, cell=0.02, max_distance=0.01)
    assert near[i, j] == pytest.approx(1.0) and near.sum() == pytest.approx(1.0)
    empty, _, _ = F.visit_histogram([away], world, max_distance=0.01)
    assert not empty.any()
    with pytest.raises(ValueError, match="cell"):
        F.visit_histogram([still], world, cell=0.0)
    with pytest.raises(ValueError, match="max_distance"):
        F.visit_histogram([still], world, max_distance=-1.0)


def test_visit_density(tmp_path, paths, world):
    out = tmp_path / "density.png"
    panels = {**paths, "Greedy": paths["GMM"][:1], "Spiral": paths["Q-EM"]}  # 4 panels: two rows
    assert_png(out, F.visit_density(panels, world, out, max_distance=0.05, title="Experiment 3", figsize=SIZE, dpi=DPI))
    with pytest.raises(ValueError, match="cell"):
        F.visit_density(paths, world, tmp_path / "d.png", cell=5.0)


# ------------------------------------------------------------------------------------ contacts
def test_covariance_ellipse_matches_known_covariance():
    # Points (+-a, 0) and (0, +-b), rotated by 30 degrees: covariance diag(a^2, b^2) * 2/3 in the rotated frame.
    a, b, theta = 0.3, 0.1, np.radians(30.0)
    base = np.array([[a, 0], [-a, 0], [0, b], [0, -b]])
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    points = base @ rotation.T + [0.05, -0.02]
    centre, width, height, angle = F.covariance_ellipse(points, n_sigma=2.0)
    np.testing.assert_allclose(centre, [0.05, -0.02], atol=1e-12)
    assert width == pytest.approx(4 * np.sqrt(2 * a**2 / 3))
    assert height == pytest.approx(4 * np.sqrt(2 * b**2 / 3))
    assert angle == pytest.approx(30.0)
    _, w1, _, _ = F.covariance_ellipse(points, n_sigma=1.0)
    assert w1 == pytest.approx(width / 2)
    with pytest.raises(ValueError, match="at least 2"):
        F.covariance_ellipse(points[:1])
    with pytest.raises(ValueError, match="points"):
        F.covariance_ellipse(np.zeros((4, 3)))


def test_first_contacts(tmp_path, world, rng):
    contacts = {"GMM": np.column_stack([np.zeros(10), rng.normal(0.1, 0.05, 10), rng.normal(0.05, 0.02, 10)]),
                "Q-EM": np.array([[0.0, 0.0, 0.0]]),  # one contact: no ellipse
                "Greedy": np.empty((0, 3))}
    out = tmp_path / "contacts.png"
    assert_png(out, F.first_contacts(contacts, world, out, figsize=SIZE, dpi=DPI))
    with pytest.raises(ValueError, match="no contact"):
        F.first_contacts({"GMM": np.empty((0, 3))}, world, out)
    with pytest.raises(ValueError, match="contacts\\['GMM'\\]"):
        F.first_contacts({"GMM": np.zeros((3, 2))}, world, out)


# --------------------------------------------------------------------------------------- value
WIDE = (9.0, 3.0)  # three panels and a colour bar


def test_value_function(tmp_path, world, rng):
    beliefs = np.column_stack([rng.uniform(0, 0.5, 300), rng.uniform(-0.4, 0.4, 300),
                               rng.uniform(-0.2, 0.2, 300), rng.normal(-5, 1, 300)])
    values = np.exp(-np.sum(beliefs[:, :3] ** 2, axis=1) / 0.05)
    out = tmp_path / "value.png"
    assert_png(out, F.value_function(beliefs, values, world, out, threshold=0.25, figsize=WIDE, dpi=DPI),
               size=WIDE)
    assert_png(out, F.value_function(beliefs[:, :3], values, world, out, max_points=50, figsize=WIDE, dpi=DPI),
               size=WIDE)


def test_value_function_nothing_above_threshold_still_draws(tmp_path, world, caplog):
    out = tmp_path / "value.png"
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.studies.common.figures.value"):
        F.value_function(np.zeros((5, 4)) + [0.1, 0, 0, -5], np.zeros(5), world, out, threshold=0.5,
                         figsize=WIDE, dpi=DPI)
    assert out.stat().st_size > 0
    assert "no belief" in caplog.text


@pytest.mark.parametrize("beliefs, values, match", [
    (np.zeros((5, 2)), np.zeros(5), "beliefs"),
    (np.zeros((5, 4)), np.zeros(4), "values has 4"),
    (np.zeros((5, 4)), np.full(5, np.nan), "values contains NaN"),
])
def test_value_function_bad_input(tmp_path, world, beliefs, values, match):
    with pytest.raises(ValueError, match=match):
        F.value_function(beliefs, values, world, tmp_path / "v.png")


# ------------------------------------------------------------------------------- vector fields
def test_gmr_fields_match_the_gaussian_conditional():
    """One Gaussian over [xdot, ydot, zdot, x, y, z, H]: both fields are the linear conditional mean."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    cov = A @ A.T + 7 * np.eye(7)
    mean = rng.normal(size=7)
    model = GaussianMixture.from_parameters([1.0], mean[None], cov[None])
    query = rng.normal(size=(6, 4))
    out, inp = [0, 1, 2], [3, 4, 5, 6]
    expected = mean[out] + (cov[np.ix_(out, inp)] @ np.linalg.solve(cov[np.ix_(inp, inp)], (query - mean[inp]).T)).T
    np.testing.assert_allclose(vector_fields._gmr_field(model, inp, out, query), expected, rtol=1e-10)
    # Outputs asked in another order come back in that order.
    np.testing.assert_allclose(vector_fields._gmr_field(model, inp, [2, 0, 1], query), expected[:, [2, 0, 1]], rtol=1e-10)
    # Marginalising H out: condition on the position only.
    pos = [3, 4, 5]
    expected = mean[out] + (cov[np.ix_(out, pos)] @ np.linalg.solve(cov[np.ix_(pos, pos)], (query[:, :3] - mean[pos]).T)).T
    np.testing.assert_allclose(vector_fields._marginal_field(model, pos, out, query[:, :3]), expected, rtol=1e-10)


def test_policy_vector_fields(tmp_path, policy_gmm):
    out = tmp_path / "field.png"
    assert_png(out, F.policy_vector_fields(policy_gmm, out, qem=policy_gmm, arrows=(9, 5), figsize=SIZE, dpi=DPI))
    # Another data layout: [x, y, z, H, xdot, ydot, zdot].
    order = [3, 4, 5, 6, 0, 1, 2]
    swapped = GaussianMixture.from_parameters(policy_gmm.weights_, policy_gmm.means_[:, order],
                                              policy_gmm.covariances_[:, order][:, :, order])
    assert_png(out, F.policy_vector_fields(swapped, out, entropies=(-8.0,), input_indices=(0, 1, 2, 3),
                                           output_indices=(4, 5, 6), arrows=(5, 3), figsize=SIZE, dpi=DPI))


@pytest.mark.parametrize("kwargs, match", [
    ({"input_indices": (3, 4, 5)}, "input_indices"),
    ({"input_indices": (2, 4, 5, 6)}, "distinct"),
    ({"input_indices": (3, 4, 5, 9)}, "distinct"),
    ({"entropies": ()}, "entropies"),
    ({"entropies": (np.nan,)}, "entropies"),
    ({"plane_x": np.inf}, "plane_x"),
    ({"arrows": (1, 5)}, "arrows"),
    ({"qem": "not a model"}, "qem"),
])
def test_policy_vector_fields_bad_input(tmp_path, policy_gmm, kwargs, match):
    with pytest.raises(ValueError, match=match):
        F.policy_vector_fields(policy_gmm, tmp_path / "f.png", **kwargs)
    with pytest.raises(ValueError, match="gmm"):
        F.policy_vector_fields(object(), tmp_path / "f.png")


# ------------------------------------------------------------------------------ demonstrations
def test_best_and_worst():
    scores = np.array([0.5, 2.0, -1.0, 2.0, 0.0, 3.0])
    best, worst = F.best_and_worst(scores, 2)
    assert best.tolist() == [5, 1] and worst.tolist() == [2, 4]
    best, worst = F.best_and_worst(scores, 10)  # lowered to 3: disjoint
    assert best.tolist() == [5, 1, 3] and worst.tolist() == [2, 4, 0]
    with pytest.raises(ValueError, match="k"):
        F.best_and_worst(scores, 0)
    with pytest.raises(ValueError, match="at least 2"):
        F.best_and_worst(scores[:1], 1)


def test_best_worst_demonstrations(tmp_path, world, rng):
    demos = [_path(rng, [0.45, rng.uniform(-0.4, 0.4), rng.uniform(0.05, 0.2)]) for _ in range(6)]
    out = tmp_path / "bw.png"
    assert_png(out, F.best_worst_demonstrations(demos, rng.random(6), world, out, k=2, figsize=SIZE, dpi=DPI))
    with pytest.raises(ValueError, match="scores has 5"):
        F.best_worst_demonstrations(demos, rng.random(5), world, out)
    with pytest.raises(ValueError, match="demos\\[1\\]"):
        F.best_worst_demonstrations([demos[0], np.zeros((3, 4))], rng.random(2), world, out)
