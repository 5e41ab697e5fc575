"""The teachers study: statistics checked against independent formulas, a tiny end-to-end run, saving."""
import json

import numpy as np
import pytest
from scipy import stats

from pbdpomdp.protocol import run_protocol
from pbdpomdp.io.dataset import Demonstration
from pbdpomdp.studies import teachers as S


def synthetic_trials(seed=0, per_socket=15, socket_effect=-4.0):
    """Rows like trial_statistics' for the thesis's balanced design (10 subjects x 2 sockets)."""
    rng = np.random.default_rng(seed)
    subject_effect = rng.normal(0, 3, 10)
    rows = []
    for t in range(1, 11):
        group = "A" if t <= 5 else "B"
        for socket in "AB":
            for k in range(per_socket):
                time = 12 + subject_effect[t - 1] + (socket_effect if socket == "B" else 0) + rng.normal(0, 4)
                rows.append({"teacher": t, "group": group, "socket": socket, "trial": k,
                             "label": S._LABELS[(group, socket)], "success": True, "duration": 30.0,
                             "time_to_edge": float(rng.gamma(2, 4)), "distance_to_edge": float(rng.uniform(1, 2)),
                             "distance_searched": float(rng.uniform(1, 2) + (1.5 if t in (5, 7) else 0)),
                             "time_to_connect": float(time), "distance_to_connect": 0.1})
    return rows


def test_socket_anova_is_scipys_one_way_anova():
    rows = synthetic_trials()
    result = S.socket_anova(rows)
    a = [r["time_to_connect"] for r in rows if r["socket"] == "A"]
    b = [r["time_to_connect"] for r in rows if r["socket"] == "B"]
    expected = stats.f_oneway(a, b)
    assert result["F"] == pytest.approx(expected.statistic) and result["p"] == pytest.approx(expected.pvalue)
    assert result["difference"] == pytest.approx(np.mean(a) - np.mean(b))
    assert result["df"] == [1, len(rows) - 2]


def test_linear_model_matches_independent_formulas_on_a_balanced_design():
    rows = synthetic_trials()
    model = S.linear_model(rows)
    y = np.array([r["time_to_connect"] for r in rows])
    n = len(rows)
    assert model["rank"] == 11 and model["df_resid"] == n - 11  # group is aliased with the subjects
    # residuals of subjects + socket by within-subject demeaning (an independent route to the full fit)
    subject = np.array([r["teacher"] for r in rows])
    socket = np.array([r["socket"] == "B" for r in rows], dtype=float)
    yd, sd = y.copy(), socket.copy()
    for s in range(1, 11):
        yd[subject == s] -= y[subject == s].mean()
        sd[subject == s] -= socket[subject == s].mean()
    slope = (sd @ yd) / (sd @ sd)
    assert model["socket_effect"] == pytest.approx(slope)
    assert model["rss"] == pytest.approx(float(np.sum((yd - slope * sd) ** 2)))
    assert -6 < model["socket_effect"] < -2  # the −4 s built into the data
    # balanced: sequential group SS = between-group SS; subject(group) SS from subject and group means
    group = np.array([r["group"] for r in rows])
    grand = y.mean()
    ss_group = sum((group == g).sum() * (y[group == g].mean() - grand) ** 2 for g in "AB")
    ss_subject = sum((subject == s).sum() * (y[subject == s].mean() - y[group == group[subject == s][0]].mean()) ** 2
                     for s in range(1, 11))
    type1 = {r["term"]: r for r in model["type1"]}
    assert type1["group"]["ss"] == pytest.approx(ss_group) and type1["group"]["df"] == 1
    assert type1["subject"]["ss"] == pytest.approx(ss_subject) and type1["subject"]["df"] == 8
    f_nested = (ss_group / 1) / (ss_subject / 8)
    assert model["group_nested"]["F"] == pytest.approx(f_nested)
    assert model["group_nested"]["p"] == pytest.approx(stats.f.sf(f_nested, 1, 8))
    type2 = {r["term"]: r for r in model["type2"]}
    assert type2["group"]["df"] == 0 and type2["group"]["F"] is None and "aliased" in type2["group"]["note"]
    assert type2["socket"]["p"] < 1e-6  # a 4 s effect against 4 s noise on 300 trials
    ms_resid = model["rss"] / model["df_resid"]
    assert type2["socket"]["F"] == pytest.approx(type2["socket"]["ss"] / ms_resid)


def test_linear_model_refuses_too_little_data():
    rows = synthetic_trials(per_socket=1)[:6]
    assert "error" in S.linear_model(rows)


def test_tables_and_findings_on_synthetic_rows():
    rows = synthetic_trials()
    results = S.Results(S.Config(), rows)
    labels = [r["label"] for r in results.table]
    assert labels == ["A", "B*", "A*", "B", "all"]
    row_a = results.table[0]
    a_times = [r["time_to_connect"] for r in rows if r["group"] == "A" and r["socket"] == "A"]
    assert row_a["connect_mean"] == pytest.approx(np.mean(a_times))
    assert row_a["connect_sd"] == pytest.approx(np.std(a_times, ddof=1))
    assert results.worst_two == [5, 7]
    verdicts = {f.claim: f.verdict for f in results.findings()}
    assert verdicts["Connecting takes longer with socket A than with socket B (one-way ANOVA)"] == "reproduced"
    assert verdicts["Teachers #5 and #7 are the worst two (distance to the socket's edge)"] == "reproduced"
    text = results.summary_markdown()
    assert "Type II" in text and "aliased" in text and "F(1, 298)" in text
    json.dumps(results.to_json())  # JSON-able


def test_trial_statistics_of_a_handmade_demonstration():
    t = np.arange(6) * 0.5
    path = np.array([[0.3, 0, 0], [0.2, 0, 0], [0.1, 0, 0], [0.0, 0.1, 0], [0.0, 0.1, 0.1], [0.0, 0.1, 0.1]])
    demo = Demonstration(time=t, velocity=np.zeros((6, 3)), angular_velocity=np.zeros((6, 3)), wrench=np.zeros((6, 6)),
                         feature=np.zeros(6, dtype=int), true_position=path,
                         meta={"teacher": 3, "group": "A", "socket": "B", "trial": 4}, edge_at=3, connected_at=5)
    row = S.trial_statistics(demo)
    assert row["label"] == "A*" and row["success"]
    assert row["time_to_edge"] == pytest.approx(1.5) and row["time_to_connect"] == pytest.approx(1.0)
    assert row["distance_to_edge"] == pytest.approx(0.2 + 0.1 * np.sqrt(2))
    assert row["distance_to_connect"] == pytest.approx(0.1)
    unfinished = demo.replace(edge_at=None, connected_at=None)
    row = S.trial_statistics(unfinished)
    assert row["time_to_edge"] is None and row["distance_searched"] == pytest.approx(0.3 + 0.1 * np.sqrt(2))
    with pytest.raises(ValueError, match="teacher"):
        S.trial_statistics(demo.replace(meta={"group": "A"}))


def test_config_validation_and_helpers():
    assert S.Config().trials_per_socket == 15 and len(S.Config().teachers) == 10
    quick = S.Config.quick()
    assert quick.trials_per_socket < 15
    assert S.Config().scaled(0.2).trials_per_socket == 3
    assert S.Config.quick().to_json()["teachers"] == list(quick.teachers)
    for bad in (dict(seed=-1), dict(trials_per_socket=0), dict(teachers=(0,)), dict(teachers=(1, 1)),
                dict(time_limit=0.0), dict(alpha=1.5)):
        with pytest.raises(ValueError):
            S.Config(**bad)
    with pytest.raises(ValueError, match="factor"):
        S.Config().scaled(0)
    with pytest.raises(ValueError, match="DemoSet"):
        S.from_demos([])


def test_tiny_run_saves_and_agrees_with_the_protocol(tmp_path):
    config = S.Config(trials_per_socket=1, teachers=(4, 9), time_limit=25.0, seed=3)
    results = S.run(config)
    assert len(results.trials) == 4
    demos = run_protocol(3, 1, teachers=[4, 9], time_limit=25.0)
    assert S.from_demos(demos, config).trials == results.trials  # the study's tasks are the protocol's trials
    files = results.save(tmp_path)
    names = {f.name for f in files}
    assert names == {"results.json", "teachers.png", "report.md"}
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["config"]["seed"] == 3 and len(data["trials"]) == 4
    report = (tmp_path / "report.md").read_text()
    assert "seed: 3" in report and "Findings of the thesis" in report
    assert (tmp_path / "figures" / "teachers.png").stat().st_size > 1000


def test_after_the_search_studies_ran_the_protocol_the_study_reports_on_it(tmp_path):
    """``study all``: the teachers study takes the socket-A trials exp1 simulated (same seed and trials;
    each trial seeded by (teacher, trial), so these are the trials it would simulate, as the test above
    shows) and simulates only the socket-B ones; the result is the whole protocol's."""
    from pbdpomdp.protocol import run_protocol
    from pbdpomdp.studies.common.runner import Runner
    from pbdpomdp.studies.common.search import cached_teacher_demonstrations, teacher_demonstrations

    config = S.Config(trials_per_socket=1, teachers=(4, 9), seed=5)
    assert cached_teacher_demonstrations(5, 1) is None
    demos = teacher_demonstrations(5, 1)
    assert cached_teacher_demonstrations(5, 1) is demos
    assert {d.meta["socket"] for d in demos} == {"A"} and len(demos) == 10  # one socket-A trial a teacher
    whole = run_protocol(5, 1, teachers=[4, 9])
    for part, full in zip(demos.select(teacher=[4, 9]), whole.select(socket="A"), strict=True):
        assert part.meta["trial"] == full.meta["trial"]  # the same trials, simulated alike (beliefs added)
        assert np.array_equal(part.true_position, full.true_position) and np.array_equal(part.feature, full.feature)
    store = tmp_path / "rollouts"
    shared = S.run(config, runner=Runner(store=store))
    assert shared.trials == S.from_demos(whole, config).trials and len(shared.trials) == 4
    simulated = [json.loads(f.read_text()) for f in store.glob("teachers__*.json")]
    assert sorted(r["trials"][0]["socket"] for r in (s["result"] for s in simulated)) == ["B", "B"]  # socket B only
    other = S.run(S.Config(trials_per_socket=1, teachers=(4,), seed=5, time_limit=1.0),
                  runner=Runner(store=tmp_path / "other"))
    assert len(other.trials) == 2 and all(r["duration"] <= 1.0 + 1e-9 for r in other.trials)  # simulated
