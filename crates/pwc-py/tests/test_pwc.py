"""The Python package against the command line: for each example the report equals the CLI's
report.json (numbers, not timings); dtypes and shapes; ValueError with the CLI's message on bad
input; an xarray Dataset gives the file's result; pickling; a dask.distributed LocalCluster with
two worker processes solves 32 float problems like the serial solves, a bad one in its slot."""

import glob
import json
import os
import pickle
import subprocess

import numpy as np
import pytest

import pwc

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
EXAMPLES = sorted(glob.glob(os.path.join(ROOT, "examples", "*.toml")))
OCEAN = os.path.join(ROOT, "assets", "ocean")
PWC_BIN = os.environ.get("PWC_BIN", os.path.join(ROOT, "target", "release", "pwc"))


def numbers(v):
    """A report without its timings (keys ending in "seconds")."""
    if isinstance(v, dict):
        return {k: numbers(x) for k, x in v.items() if not k.endswith("seconds")}
    if isinstance(v, list):
        return [numbers(x) for x in v]
    return v


def close(x, y, rel=1e-9, abs_=1e-12):
    """Equal structure and equal values, floats to rel/abs tolerance."""
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(close(x[k], y[k], rel, abs_) for k in x)
    if isinstance(x, list):
        return isinstance(y, list) and len(x) == len(y) and all(close(u, v, rel, abs_) for u, v in zip(x, y))
    if isinstance(x, float) and isinstance(y, (int, float)) and not isinstance(y, bool):
        return abs(x - y) <= abs_ + rel * max(abs(x), abs(y))
    return x == y


def cli_report(path, tmp_path):
    out = tmp_path / "report.json"
    subprocess.run([PWC_BIN, "solve", path, "--json", str(out), "--quiet"], check=True)
    return json.loads(out.read_text())


@pytest.mark.parametrize("path", EXAMPLES, ids=os.path.basename)
def test_examples_equal_cli_report(path, tmp_path):
    if not os.path.exists(PWC_BIN):
        pytest.skip("no pwc binary: cargo build --release")
    if os.path.basename(path) == "odin.toml" and os.environ.get("PWC_FAST"):
        pytest.skip("PWC_FAST")
    if os.path.basename(path) == "odin_ensemble.toml" and os.environ.get("PWC_FAST"):
        pytest.skip("PWC_FAST")
    r = pwc.solve(pwc.Problem.from_toml(path))
    assert numbers(r.report) == numbers(cli_report(path, tmp_path))
    np.testing.assert_array_equal(r.switching_times, r.report["switching_times_s"])
    np.testing.assert_array_equal(r.values, np.array(r.report["values"]))
    np.testing.assert_array_equal(r.final_state, r.report["final_state"])
    if "[ensemble]" in open(path).read():
        # The ensemble's figures as arrays and floats, the report's numbers.
        e, block = r.ensemble, r.report["ensemble"]
        assert len(e) == block["member_count"] == len(e.trajectories)
        assert e.worst_error == block["worst_error"] and e.nominal.worst_error == block["nominal"]["worst_error"]
        np.testing.assert_array_equal(e.final_states, [m["final_state"] for m in block["members"]])
        assert e.errors.max() == e.worst_error and int(np.argmax(e.errors)) == e.worst_member
    else:
        assert r.ensemble is None


DI = os.path.join(ROOT, "examples", "double_integrator.toml")


def test_dtypes_and_shapes():
    p = pwc.Problem.from_toml(DI)
    r = pwc.solve(p, switchings=3)
    assert r.switching_times.dtype == np.float64 and r.switching_times.shape == (3,)
    assert r.values.dtype == np.float64 and r.values.shape == (4, 1)
    assert r.final_state.shape == (2,)
    t, x = r.trajectory
    assert t.ndim == 1 and x.shape == (t.shape[0], 2) and x.dtype == np.float64
    assert t[0] == 0.0 and t[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(x[-1], r.final_state, rtol=0, atol=1e-12)
    assert np.all(np.diff(t) > 0)
    assert r.report["switchings"] == 3
    # The given control simulated again lands on the same final state.
    s = pwc.simulate(p, r.switching_times, r.values)
    np.testing.assert_allclose(s.final_state, r.final_state, atol=1e-12)


def test_problem_from_python_values_equals_file():
    t = [0.0, 0.5, 0.8, 1.5, 2.5, 3.0, 4.0]
    u = np.array([1, -1, 1, -1, 1, -1, -1], dtype=float)  # one row per knot, as the CSV
    p = pwc.Problem(
        model={"kind": "expr", "states": ["x", "v"], "controls": ["u"], "rhs": ["v", "u"],
               "units": {"x": "m", "v": "m/s", "u": "m/s^2"}},
        x0=np.zeros(2), horizon=4.0, reference=(np.array(t), u), lower=[-1.0], upper=[1.0],
        switchings=2, weights=[1.0, 1.0], norm="2", step_s=0.01,
    )
    a = pwc.solve(p).report
    b = pwc.solve(pwc.Problem.from_toml(DI)).report
    assert numbers(a) == numbers(b)


def test_settings_and_sweep():
    p = pwc.Problem.from_toml(DI)
    r = pwc.solve(p, switchings=2, seed=7, starts=1)
    assert r.report["switchings"] == 2
    s = pwc.sweep(p, [1, 2, 3])
    assert [k for k in s if k != "report"] == [1, 2, 3]
    assert s["report"]["switchings"] == [1, 2, 3]
    assert all(s[k].ok for k in (1, 2, 3))
    with pytest.raises(ValueError, match="solver.setp_s"):
        pwc.solve(p, setp_s=0.1)
    # The step QP by factor updates ends where the default does on this easy problem: equal to
    # 1e-6 relative, or both below 1e-9 (the target reached to rounding, where the screening's
    # check can keep another start: 7.452e-13 against 7.447e-13).
    q = pwc.solve(p, switchings=2, step_qp="updated").report["final_error_norm"]
    d = pwc.solve(p, switchings=2).report["final_error_norm"]
    assert abs(q - d) <= 1e-6 * max(q, d) or max(q, d) <= 1e-9, (q, d)
    with pytest.raises(ValueError, match="unknown variant"):
        pwc.solve(p, switchings=2, step_qp="fast")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(model="nope", x0=[0.0], horizon=1.0), "model.kind"),
        (dict(model="pendulum", x0=[0.0], horizon=1.0), "problem.x0"),
        (dict(model="pendulum", x0=[0.0, 0.0], horizon=-1.0), "problem.horizon"),
        (dict(model="pendulum", x0=[0.0, 0.0], horizon=1.0, reference=([0.0, 1.0], [[1.0, 2.0]])),
         "reference.u"),
        (dict(model="pendulum", x0=[0.0, 0.0], horizon=1.0, lower=[1.0], upper=[0.0]), "control"),
        (dict(model={"kind": "expr", "states": ["x"], "controls": ["u"], "rhs": ["x +"]},
              x0=[0.0], horizon=1.0), "model.rhs"),
    ],
)
def test_bad_input_raises_value_error_with_the_cli_message(kwargs, message):
    # Some keys are checked when the problem is built, the reference when it is solved.
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        pwc.solve(pwc.Problem(**kwargs), switchings=1)


def test_bad_file_messages_equal_cli(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(open(DI).read().replace("switchings = 2", "switchngs = 2"))
    with pytest.raises(ValueError) as e:
        pwc.Problem.from_toml(str(f))
    assert "did you mean `switchings`?" in str(e.value)
    if os.path.exists(PWC_BIN):
        o = subprocess.run([PWC_BIN, "solve", str(f)], capture_output=True, text=True)
        assert o.returncode == 2 and str(e.value) in o.stderr
    with pytest.raises(ValueError, match="no such problem file"):
        pwc.Problem.from_toml(str(tmp_path / "missing.toml"))
    with pytest.raises(ValueError, match="problem.switchings"):
        pwc.solve(pwc.Problem(model="pendulum", x0=[0.1, 0.0], horizon=1.0,
                              reference={"kind": "time-optimal", "target": [0.0, 0.0]}))


def test_pickle_round_trip():
    p = pwc.Problem.from_toml(DI)
    q = pickle.loads(pickle.dumps(p))
    assert q.toml == p.toml and q.horizon_s == p.horizon_s
    r = pwc.solve(p)
    s = pickle.loads(pickle.dumps(r))
    assert s.report == r.report
    np.testing.assert_array_equal(s.trajectory.x, r.trajectory.x)


def float_problem(currents=None, start=(10.637, 68.746), horizon="6h", switchings=2):
    """A small float problem: 6 h from the example's start, 2 switchings, coarse planner."""
    return pwc.Problem(
        model={"kind": "float"}, currents=currents, start=list(start),
        start_time="2016-02-01T12:00:00Z", goal=[10.6, 68.76], tolerance_m=400,
        horizon=horizon, switchings=switchings, lower=[0.0], upper=[500.0], min_dwell=1800,
        reference={"kind": "planner"}, starts=1,
    )


def test_xarray_dataset_equals_file():
    xr = pytest.importorskip("xarray")
    path = os.path.join(OCEAN, "Arctic20_1to5Feb_2016.nc")  # NetCDF-3, read by scipy
    ds = xr.open_dataset(path, decode_times=False, mask_and_scale=False)
    a = pwc.solve(float_problem(currents=path)).report
    b = pwc.solve(float_problem(currents=ds)).report
    # The currents' description names its source (the file, or "xarray.Dataset"); both are read
    # in the scenario's window of time and space (docs/problem-file.md), so the grid read, the
    # land search (no land within reach: None) and every number are the same.
    da, db = a.pop("currents").split(": ", 1)[1], b.pop("currents").split(": ", 1)[1]
    assert da == db and "grid 11 x 11" in da and "17 depths 0..3000 m" in da
    assert a["min_distance_to_land_m"] is None and b["min_distance_to_land_m"] is None
    assert numbers(a) == numbers(b)
    # The pickled problem carries the Dataset's bytes.
    c = pwc.solve(pickle.loads(pickle.dumps(float_problem(currents=ds)))).report
    c.pop("currents")
    assert numbers(c) == numbers(b)


def test_batch_in_process_keeps_order_and_failures():
    p = pwc.Problem.from_toml(DI)
    bad = pwc.Problem(model="pendulum", x0=[0.1, 0.0], horizon=1.0,
                      reference={"kind": "time-optimal", "target": [0.0, 0.0]})
    out = pwc.batch([p, bad, p], switchings=[1, None, 3])
    assert [o.ok for o in out] == [True, False, True]
    assert out[0].report["switchings"] == 1 and out[2].report["switchings"] == 3
    assert out[1].kind == "ValueError" and "problem.switchings" in out[1].message
    with pytest.raises(ValueError):
        out[1].raise_()


def test_dask_local_cluster_equals_serial():
    distributed = pytest.importorskip("dask.distributed")
    starts = [(10.637 + 0.004 * (i % 8), 68.746 + 0.004 * (i // 8)) for i in range(32)]
    problems = [float_problem(start=s) for s in starts]
    # Bad input found when solving: 40 pieces of at least 30 min do not fit in 6 h.
    problems[13] = float_problem(switchings=39)
    serial = pwc.batch(problems)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            out = pwc.batch(problems, client=client)
    assert len(out) == 32
    assert not out[13].ok and out[13].index == 13 and "control.min_dwell" in out[13].message
    assert out[13] == serial[13]
    for i, (a, b) in enumerate(zip(out, serial)):
        if i != 13:
            assert a.ok and b.ok, (i, a, b)
            assert numbers(a.report) == numbers(b.report), i


def test_load_manifest(tmp_path):
    import shutil
    shutil.copy(DI, tmp_path / "di.toml")
    shutil.copy(os.path.join(ROOT, "examples", "bang_bang.csv"), tmp_path / "bang_bang.csv")
    (tmp_path / "m.toml").write_text('[grid]\nproblem = "di.toml"\nswitchings = [1, 2]\n')
    ps = pwc.load_manifest(str(tmp_path / "m.toml"))
    assert [p.switchings for p in ps] == [1, 2]
    with pytest.raises(ValueError, match="grid.problem"):
        (tmp_path / "bad.toml").write_text('[grid]\nswitchings = [1]\n')
        pwc.load_manifest(str(tmp_path / "bad.toml"))


ENS = os.path.join(ROOT, "examples", "integrator_ensemble.toml")


def test_ensemble_solve_and_simulate_as_arrays(tmp_path):
    """x' = b u with b = 1, 0.5, 2 and one schedule aiming all at x(T) = 1: the minimax optimum
    0.6 (closed form), the nominal schedule's worst 1.0; per-member arrays agree with the
    trajectories, the CLI's report, a simulation of the same schedule, a pickle round trip and
    the same problem built from Python values."""
    p = pwc.Problem.from_toml(ENS)
    r = pwc.solve(p)
    e = r.ensemble
    assert isinstance(e, pwc.Ensemble) and len(e) == 3 and e.objective == "worst"
    assert e.labels[0] == "nominal"
    assert e.errors.dtype == np.float64 and e.errors.shape == (3,)
    assert e.final_states.shape == (3, 1)
    assert e.worst_error == pytest.approx(0.6, abs=1e-6)
    assert e.nominal.worst_error == pytest.approx(1.0, abs=1e-6)
    assert e.worst_error_reduction == pytest.approx(e.nominal.worst_error - e.worst_error)
    assert e.nominal.nominal is None and e.miss_m is None and e.final_lonlat is None
    np.testing.assert_array_equal(e.switching_times, r.switching_times)
    for traj, xf in zip(e.trajectories, e.final_states):
        assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(1.0)
        np.testing.assert_array_equal(traj.x[-1], xf)
    assert len(e.nominal.trajectories) == 3
    # Member 0 is the nominal one: the top-level final state is its.
    np.testing.assert_array_equal(r.final_state, e.final_states[0])
    if os.path.exists(PWC_BIN):
        assert numbers(r.report) == numbers(cli_report(ENS, tmp_path))
    # The schedule simulated on the ensemble: the same figures, no nominal schedule.
    s = pwc.simulate(p, r.switching_times, r.values)
    assert s.ensemble.nominal is None
    np.testing.assert_allclose(s.ensemble.errors, e.errors, rtol=0, atol=1e-12)
    q = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(q.ensemble.trajectories[2].x, e.trajectories[2].x)
    b = pwc.Problem(
        model={"kind": "linear", "a": [[0.0]], "b": [[1.0]], "lower": [0.0], "upper": [2.0]},
        x0=[0.0], horizon=1.0, reference=([0.0, 1.0], [1.0]), switchings=1, step_s=0.01,
        target=[1.0], ensemble_objective="worst",
        ensemble={"members": [{"b[0][0]": 0.5}, {"b[0][0]": 2.0}]},
    )
    assert numbers(pwc.solve(b).report) == numbers(r.report)
    # A batch: the ensemble problem and a plain one.
    out = pwc.batch([p, pwc.Problem.from_toml(DI)])
    assert out[0].ensemble.worst_error == e.worst_error and out[1].ensemble is None


def test_ensemble_bad_input_is_value_error():
    text = open(ENS).read()
    with pytest.raises(ValueError, match="ensemble.members"):
        pwc.solve(pwc.Problem.from_text(text.replace('members = [ { "b[0][0]" = 0.5 }, { "b[0][0]" = 2.0 } ]', "members = []")))
    with pytest.raises(ValueError, match="problem.switchings"):
        pwc.solve(pwc.Problem.from_text(text.replace("switchings = 1", 'switchings = "auto"')))
