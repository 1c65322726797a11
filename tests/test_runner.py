"""The sweep runner: identical tables across backends, checkpoints/resume, errors caught."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from benchmark_scripts import load_benchmark

from merge_marl.eval import runner
from merge_marl.eval.runner import Task, comparable, make_tasks, run_sweep, run_task
from merge_marl.registry import register_policy

# short episodes of the cheap reference policy keep every test fast
SHORT = {"duration_s": 15.0}


def _tasks(n_seeds: int = 4, scenarios=("S1", "random")) -> list[Task]:
    return make_tasks(["constant-speed"], list(scenarios), range(n_seeds), SHORT)


@pytest.fixture(scope="module")
def serial_table() -> pd.DataFrame:
    return run_sweep(_tasks(), workers=1).frame()


def test_rows_have_ids_metrics_error_and_are_seeded(serial_table):
    df = serial_table
    assert list(df.columns[:3]) == ["policy", "scenario", "seed"]
    assert {"error", "wall_s", "collision", "mean_ttc", "mean_jerk_mv"} <= set(df.columns)
    assert len(df) == 8 and (df["error"] == "").all()
    assert list(df["seed"]) == [0, 1, 2, 3] * 2
    # the random family draws a different layout per seed: the rows really differ
    rnd = df[df["scenario"] == "random"]
    assert rnd["mean_jerk_mv"].nunique() > 1
    # same task twice -> the same metrics
    again = comparable(run_sweep(_tasks()[:2], workers=1).frame())
    pd.testing.assert_frame_equal(again, comparable(df.iloc[:2])[again.columns],
                                  check_exact=True)


def test_local_processes_give_the_identical_table(serial_table):
    res = run_sweep(_tasks(), workers=2)
    assert res.ran == 8 and res.resumed == 0
    pd.testing.assert_frame_equal(comparable(res.frame()), comparable(serial_table),
                                  check_exact=True)


def test_an_mpc_planner_gives_the_identical_table_in_processes():
    # CVXPY + Clarabel solves in fresh spawned interpreters reproduce the serial bits
    tasks = make_tasks(["ne-mpc"], ["S1"], [0, 1], SHORT)
    serial = run_sweep(tasks, workers=1).frame()
    assert (serial["error"] == "").all(), serial["error"].tolist()
    parallel = run_sweep(tasks[::-1], workers=2).frame().iloc[::-1].reset_index(drop=True)
    pd.testing.assert_frame_equal(comparable(parallel), comparable(serial), check_exact=True)


def test_dask_localcluster_gives_the_identical_table(serial_table):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, host="127.0.0.1",
                      protocol="tcp", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        res = run_sweep(_tasks(), scheduler=cluster.scheduler_address)
        with Client(cluster) as client:  # an existing Client object works too
            res2 = run_sweep(_tasks()[:3], scheduler=client)
    pd.testing.assert_frame_equal(comparable(res.frame()), comparable(serial_table),
                                  check_exact=True)
    part = comparable(res2.frame())
    pd.testing.assert_frame_equal(part, comparable(serial_table.iloc[:3])[part.columns],
                                  check_exact=True)


def test_checkpoints_resume_only_the_missing_tasks(tmp_path, serial_table):
    ckpt = tmp_path / "ckpt"
    tasks = _tasks()
    first = run_sweep(tasks[:3], checkpoint_dir=ckpt)
    assert (first.ran, first.resumed) == (3, 0)
    files = sorted(p.name for p in ckpt.iterdir())
    assert files == sorted(f"{t.key}.json" for t in tasks[:3])  # no temp files left behind
    # a torn temp file (as left by a crash mid-write) is ignored, not loaded
    (ckpt / f".{tasks[3].key}.json.abc.tmp").write_text('{"version": 1, "ke')
    ran = []
    second = run_sweep(tasks, checkpoint_dir=ckpt, on_row=lambda t, r: ran.append(t))
    assert (second.ran, second.resumed) == (5, 3)
    assert ran and set(ran) == set(tasks[3:])
    pd.testing.assert_frame_equal(comparable(second.frame()), comparable(serial_table),
                                  check_exact=True)
    # the wall time of the resumed rows is the original one: the checkpoint was reused as is
    assert second.rows[0]["wall_s"] == first.rows[0]["wall_s"]
    third = run_sweep(tasks, checkpoint_dir=ckpt)
    assert (third.ran, third.resumed) == (0, 8)


def test_checkpoint_of_another_task_is_not_reused(tmp_path):
    ckpt = tmp_path / "ckpt"
    a = make_tasks(["constant-speed"], ["S1"], [0], {"duration_s": 15.0})
    b = make_tasks(["constant-speed"], ["S1"], [0], {"duration_s": 12.0})
    assert a[0].key != b[0].key
    run_sweep(a, checkpoint_dir=ckpt)
    assert run_sweep(b, checkpoint_dir=ckpt).ran == 1
    # a file whose content names another task is not trusted
    path = ckpt / f"{b[0].key}.json"
    payload = json.loads(path.read_text())
    path.write_text(json.dumps({**payload, "key": "x"}))
    assert run_sweep(b, checkpoint_dir=ckpt).ran == 1
    # nor is one written by other code (another version or commit)
    payload = json.loads(path.read_text())
    assert payload["code"] == runner.code_id()
    path.write_text(json.dumps({**payload, "code": "0.0.0+other"}))
    assert run_sweep(b, checkpoint_dir=ckpt).ran == 1
    assert run_sweep(b, checkpoint_dir=ckpt).ran == 0


class _FailsOnSeed3:
    role = "av"
    description = "test AV that raises on seed 3"

    def reset(self, agent, seed=None):
        if seed == 3:
            raise RuntimeError("boom on seed 3")

    def act(self, obs):
        import numpy as np
        return np.array([0.0, 1.5 if obs[0] >= 0 else 0.0], dtype=np.float32)


def test_an_exception_becomes_an_error_row_and_the_sweep_goes_on():
    register_policy("test-fails-on-3", _FailsOnSeed3, overwrite=True)
    res = run_sweep(make_tasks(["test-fails-on-3"], ["S1"], range(5), SHORT), workers=1)
    df = res.frame()
    assert res.errors == 1 and len(df) == 5
    bad = df[df["seed"] == 3].iloc[0]
    assert bad["error"].startswith("RuntimeError: boom on seed 3")
    assert pd.isna(bad["mean_ttc"]) and pd.isna(bad["collision"])
    ok = df[df["seed"] != 3]
    assert (ok["error"] == "").all() and ok["max_jerk_mv"].notna().all()
    assert str(df["collision"].dtype) == "boolean"  # bools stay bools next to missing values
    assert run_task(Task("test-fails-on-3", "S1", 3))["error"].startswith("RuntimeError")


def test_checkpointed_errors_are_retried_unless_asked_not_to(tmp_path):
    register_policy("test-fails-on-3", _FailsOnSeed3, overwrite=True)
    tasks = make_tasks(["test-fails-on-3"], ["S1"], [2, 3], SHORT)
    assert run_sweep(tasks, checkpoint_dir=tmp_path).errors == 1
    again = run_sweep(tasks, checkpoint_dir=tmp_path)
    assert (again.ran, again.resumed, again.errors) == (1, 1, 1)
    kept = run_sweep(tasks, checkpoint_dir=tmp_path, retry_errors=False)
    assert (kept.ran, kept.resumed, kept.errors) == (0, 2, 1)


def test_bad_input_is_rejected_with_the_valid_names():
    with pytest.raises(ValueError, match=r"unknown policy name\(s\) \['nope'\].*constant-speed"):
        runner.validate(["nope"], ["S1"])
    with pytest.raises(ValueError, match=r"unknown scenario 'S9'.*S1"):
        runner.validate(["constant-speed"], ["S9"])
    with pytest.raises(ValueError, match="unknown scenario override"):
        runner.validate(["constant-speed"], ["S1"], {"duraton_s": 3})
    with pytest.raises(ValueError, match="more than once"):
        runner.validate(["constant-speed", "constant-speed"], ["S1"])
    with pytest.raises(ValueError, match="distinct"):
        make_tasks(["constant-speed"], ["S1"], [1, 1])
    with pytest.raises(ValueError, match="workers"):
        run_sweep(_tasks(1), workers=0)


def test_make_tasks_is_paired_and_policy_major():
    tasks = make_tasks(["a", "b"], ["S1", "S2"], [5, 6])
    assert [(t.policy, t.scenario, t.seed) for t in tasks] == [
        ("a", "S1", 5), ("a", "S1", 6), ("a", "S2", 5), ("a", "S2", 6),
        ("b", "S1", 5), ("b", "S1", 6), ("b", "S2", 5), ("b", "S2", 6)]
    assert len({t.key for t in tasks}) == 8


def test_soak_reports_exceptions_and_outcomes(tmp_path, capsys):
    soak = load_benchmark("soak")
    register_policy("test-fails-on-3", _FailsOnSeed3, overwrite=True)
    out = tmp_path / "soak.json"
    code = soak.main(["--episodes", "4", "--policies", "constant-speed", "test-fails-on-3",
                      "--workers", "1", "--json", str(out)])
    assert code == 1  # an episode raised
    report = {r["policy"]: r for r in json.loads(out.read_text())["report"]}
    cs, bad = report["constant-speed"], report["test-fails-on-3"]
    assert (cs["episodes"], cs["exceptions"], cs["nonfinite_episodes"]) == (4, 0, 0)
    assert (bad["exceptions"], bad["exception_messages"]) == (1, ["RuntimeError: boom on seed 3"])
    # collisions agree with the metric suite on the same random-family seeds
    ref = run_sweep(make_tasks(["constant-speed"], ["random"], range(4))).frame()
    assert cs["collisions"] == int(ref["collision"].sum())
    assert cs["merged"] == int(ref["merged"].sum())
    assert (f"| constant-speed | 4 | {cs['merged']} | {cs['merge_failures']} | "
            f"{cs['collisions']} |") in capsys.readouterr().out


def test_soak_resumes_from_its_checkpoint(tmp_path):
    soak = load_benchmark("soak")
    args = ["--episodes", "3", "--policies", "ne-mpc", "--workers", "1", "--checkpoint",
            str(tmp_path / "ck"), "--json"]
    assert soak.main([*args, str(tmp_path / "a.json")]) == 0
    files = sorted((tmp_path / "ck").iterdir())
    assert len(files) == 3
    stamps = [f.stat().st_mtime_ns for f in files]
    assert soak.main([*args, str(tmp_path / "b.json")]) == 0  # every episode from the files
    assert [f.stat().st_mtime_ns for f in sorted((tmp_path / "ck").iterdir())] == stamps
    a, b = (json.loads((tmp_path / n).read_text())["report"] for n in ("a.json", "b.json"))
    assert a == b and a[0]["solves"] > 0 and a[0]["solver_failures_per_1000_solves"] == 0.0
