"""pwc from Python: piecewise-constant controls with few switchings that track a reference.

The same problems, solver and reports as the ``pwc`` command line (docs/problem-file.md,
docs/report.md), with NumPy arrays in and out::

    import pwc
    p = pwc.Problem.from_toml("examples/double_integrator.toml")
    r = pwc.solve(p, switchings=3)
    r.switching_times, r.values, r.final_state, r.trajectory.t, r.trajectory.x
    r.report            # dict equal to the CLI's report.json

    p = pwc.Problem(model={"kind": "expr", "states": ["x", "v"], "controls": ["u"],
                           "rhs": ["v", "u"]},
                    x0=[0, 0], horizon=4.0, reference=(t, u), lower=[-1], upper=[1])

Bad input raises ``ValueError`` with the CLI's message; a failed solve raises ``SolveError``.
Problems and results pickle, so ``pwc.batch(problems, client=dask_client)`` runs one task per
problem on a dask.distributed cluster; without a client it solves them in parallel in-process
(threads in Rust, the GIL released).
"""

from __future__ import annotations

import json
import os
from typing import Any, NamedTuple, Optional, Sequence, Union

import numpy as np

from . import _pwc
from ._pwc import SolveError

__all__ = [
    "Problem",
    "Result",
    "Ensemble",
    "Failure",
    "Trajectory",
    "SolveError",
    "solve",
    "simulate",
    "sweep",
    "batch",
    "load_manifest",
]

_SOLVER_KEYS = ("step_s", "starts", "max_iter", "seed", "step_qp")


class Trajectory(NamedTuple):
    """A trajectory: step points ``t`` (s, shape (K,)) and states ``x`` (shape (K, n))."""

    t: np.ndarray
    x: np.ndarray


def _plain(v: Any) -> Any:
    """NumPy values as plain Python numbers and lists (for the TOML table)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def _currents_bytes(ds: Any) -> bytes:
    """An xarray.Dataset as the bytes of a NetCDF-3 file, in memory (scipy's writer)."""
    data = ds.to_netcdf(engine="scipy")
    return bytes(data)


def _is_dataset(v: Any) -> bool:
    return type(v).__name__ == "Dataset" and hasattr(v, "to_netcdf")


class Problem:
    """A checked problem: a problem file's sections, parsed by the CLI's parser.

    ``Problem(model=..., x0=..., horizon=..., reference=(t, u), lower=..., upper=..., ...)``
    builds the TOML table from Python values: ``model`` is a kind name (``"odin"``,
    ``"pendulum"``) or the ``[model]`` table as a dict (an expression model: ``{"kind": "expr",
    "states": [...], "controls": [...], "rhs": ["v", "u - 0.5*v*abs(v)"]}``); ``reference`` is
    ``(t, u)`` (knots in s, one row of u per piece, or one per knot as in a CSV), a CSV path, or
    a dict (``{"kind": "time-optimal", "target": [...]}``, ``{"kind": "planner"}``); ``currents``
    (float) is a path, a list of paths or an ``xarray.Dataset`` with CF names (kept in memory,
    no temporary file; read in the scenario's window of time and space, as a file is). Other ``[problem]`` keys (``start``, ``goal``, ``start_time``,
    ``tolerance_m``, ``switchings``), ``min_dwell`` (s), ``weights``, ``norm`` and the solver
    settings (``step_s``, ``starts``, ``max_iter``, ``seed``) are keywords too. ``target`` is
    ``[objective] target`` (a state vector, ``"goal"``, ``"reference"``); ``ensemble`` the
    ``[ensemble]`` table as a dict (``{"members": [{"mass": 190.0}], "perturb": {"mass": 0.1},
    "count": 16, "seed": 1, "currents": [...], "current_error": {...}, "nominal": 0}``, the keys of
    docs/problem-file.md) with ``ensemble_objective`` (``"mean"``, ``"worst"``, ``"cvar"``) and
    ``cvar_level``: then ``solve``/``simulate`` return the ensemble in ``Result.ensemble``.
    """

    def __init__(
        self,
        model: Union[str, dict],
        x0: Optional[Sequence[float]] = None,
        horizon: Union[float, str, None] = None,
        reference: Any = None,
        lower: Optional[Sequence[float]] = None,
        upper: Optional[Sequence[float]] = None,
        *,
        switchings: Optional[int] = None,
        min_dwell: Optional[float] = None,
        weights: Optional[Sequence[float]] = None,
        norm: Optional[str] = None,
        currents: Any = None,
        start: Optional[Sequence[float]] = None,
        goal: Optional[Sequence[float]] = None,
        start_time: Optional[str] = None,
        tolerance_m: Optional[float] = None,
        step_s: Optional[float] = None,
        starts: Optional[int] = None,
        max_iter: Optional[int] = None,
        seed: Optional[int] = None,
        target: Union[str, Sequence[float], None] = None,
        ensemble: Optional[dict] = None,
        ensemble_objective: Optional[str] = None,
        cvar_level: Optional[float] = None,
        dir: Union[str, os.PathLike, None] = None,
    ) -> None:
        model_table = {"kind": model} if isinstance(model, str) else dict(model)
        data = None
        cur = currents if currents is not None else model_table.get("currents")
        if cur is not None and _is_dataset(cur):
            data = _currents_bytes(cur)
            model_table.pop("currents", None)
        elif cur is not None:
            model_table["currents"] = (
                [os.fspath(c) for c in cur] if isinstance(cur, (list, tuple)) else os.fspath(cur)
            )
        table: dict = {"model": model_table}
        table["problem"] = {
            "x0": x0,
            "horizon": horizon,
            "switchings": switchings,
            "start": start,
            "goal": goal,
            "start_time": start_time,
            "tolerance_m": tolerance_m,
        }
        table["control"] = {"lower": lower, "upper": upper, "min_dwell": min_dwell}
        if reference is not None:
            if isinstance(reference, dict):
                table["reference"] = reference
            elif isinstance(reference, (str, os.PathLike)):
                table["reference"] = {"csv": os.fspath(reference)}
            else:
                t, u = reference
                u = np.asarray(u, dtype=float)
                table["reference"] = {"t": np.asarray(t, dtype=float), "u": u}
        table["objective"] = {
            "weights": weights,
            "norm": norm,
            "target": target,
            "ensemble": ensemble_objective,
            "cvar_level": cvar_level,
        }
        if ensemble is not None:
            table["ensemble"] = dict(ensemble)
        table["solver"] = {"step_s": step_s, "starts": starts, "max_iter": max_iter, "seed": seed}
        table = {k: {kk: vv for kk, vv in v.items() if vv is not None} for k, v in table.items()}
        table = {k: v for k, v in table.items() if v or k in ("model", "problem")}
        text = _pwc.toml_text(_plain(table))
        self._init(text, "<python>", os.fspath(dir) if dir is not None else os.getcwd(), data)

    def _init(self, text: str, file: str, dir: str, currents: Optional[bytes]) -> None:
        self._text, self._file, self._dir, self._currents = text, file, dir, currents
        self._raw = _pwc.parse(text, file, dir, currents)

    @classmethod
    def from_toml(cls, path: Union[str, os.PathLike]) -> "Problem":
        """Reads a problem file (relative paths inside it are relative to its folder)."""
        path = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except FileNotFoundError:
            raise ValueError(f"{path}: no such problem file") from None
        return cls._from_text(text, path, os.path.dirname(path) or ".", None)

    @classmethod
    def from_text(cls, text: str, dir: Union[str, os.PathLike] = ".") -> "Problem":
        """Parses problem-file text (relative paths are relative to ``dir``)."""
        return cls._from_text(text, "<text>", os.fspath(dir), None)

    @classmethod
    def _from_text(cls, text: str, file: str, dir: str, currents: Optional[bytes]) -> "Problem":
        p = cls.__new__(cls)
        p._init(text, file, dir, currents)
        return p

    def with_settings(self, **settings: Any) -> "Problem":
        """The same problem with ``[solver]`` keys (step_s, starts, max_iter, seed, step_qp)
        replaced (``step_qp="updated"``: the faster step QP of docs/method.md)."""
        unknown = [k for k in settings if k not in _SOLVER_KEYS]
        if unknown:
            raise ValueError(
                f"solver.{unknown[0]}: unknown setting; known: {', '.join(_SOLVER_KEYS)}"
            )
        try:
            import tomllib  # Python >= 3.11
        except ImportError:  # Python 3.9 and 3.10: the same parser from PyPI
            import tomli as tomllib

        table = tomllib.loads(self._text)
        table.setdefault("solver", {}).update({k: v for k, v in settings.items() if v is not None})
        return Problem._from_text(_pwc.toml_text(_plain(table)), self._file, self._dir, self._currents)

    @property
    def toml(self) -> str:
        """The problem as problem-file text."""
        return self._text

    @property
    def kind(self) -> str:
        return self._raw.kind

    @property
    def x0(self) -> np.ndarray:
        return self._raw.x0

    @property
    def horizon_s(self) -> float:
        return self._raw.horizon_s

    @property
    def switchings(self) -> Optional[int]:
        return self._raw.switchings

    @property
    def state_names(self) -> list:
        return self._raw.state_names

    @property
    def control_names(self) -> list:
        return self._raw.control_names

    def __reduce__(self):
        return (Problem._from_text, (self._text, self._file, self._dir, self._currents))

    def __repr__(self) -> str:
        return f"pwc.Problem(kind={self.kind!r}, horizon_s={self.horizon_s}, file={self._file!r})"


class Ensemble:
    """One schedule on every member of an ``[ensemble]`` (the report's ``ensemble`` block as
    NumPy arrays and floats; docs/report.md).

    Per member (M members, n states): ``labels`` (list of str), ``final_states`` (M, n),
    ``final_error_norms`` (M,), ``errors`` (M,: the errors the statistics count, the misses in m
    for a float aimed at its goal), ``miss_m`` and ``final_lonlat`` (M,) and (M, 2) for the float
    (else None), ``trajectories`` (list of ``Trajectory``, one per member), ``members`` (the
    report's rows, dicts). Summaries: ``mean_error``, ``rms_error``, ``worst_error``,
    ``p90_error`` (floats), ``worst_member`` (int), ``worst_member_label``, ``objective_value``.
    ``switching_times``/``values``: the schedule. ``nominal``: for a solve, the nominal member's
    own schedule on every member (an ``Ensemble``; its ``nominal`` is None), with
    ``worst_error_reduction`` (float, the nominal's worst error minus this one's; inf where the
    nominal schedule strands). ``stranded``: indices of members on which the schedule could not be
    flown to the end (their ``errors`` are inf, ``miss_m``/``final_lonlat`` NaN).
    """

    def __init__(
        self,
        block: dict,
        switching_times: np.ndarray,
        values: np.ndarray,
        trajectories: Optional[list],
        nominal_trajectories: Optional[list] = None,
        top: Optional[dict] = None,
    ) -> None:
        top = block if top is None else top
        rows = block["members"]
        self.members: list = rows
        self.objective: str = top["objective"]
        self.target: str = top["target"]
        self.error_unit: str = top["error_unit"]
        self.labels: list = [r["label"] for r in rows]
        self.final_states = np.array([r["final_state"] for r in rows], dtype=float)
        self.final_error_norms = np.array([r["final_error_norm"] for r in rows], dtype=float)
        # Members on which the schedule could not be flown to the end (the report's
        # ``stranded``): no final position or miss (NaN), error +inf.
        self.stranded: list = [i for i, r in enumerate(rows) if "stranded" in r]
        flown = [r for r in rows if "stranded" not in r]
        has_miss = bool(flown) and all("miss_m" in r for r in flown)
        nan2 = [float("nan")] * 2
        self.miss_m = (
            np.array([r.get("miss_m", float("nan")) for r in rows], dtype=float)
            if has_miss else None
        )
        has_ll = bool(flown) and all("final_lonlat" in r for r in flown)
        self.final_lonlat = (
            np.array([r.get("final_lonlat", nan2) for r in rows], dtype=float) if has_ll else None
        )
        goal = top["target"] == "goal" and has_miss
        self.errors = (self.miss_m if goal else self.final_error_norms).copy()
        self.errors[self.stranded] = np.inf
        # Statistics over stranded members are +inf (null in the report).
        for k in ("mean_error", "rms_error", "worst_error", "p90_error", "objective_value"):
            setattr(self, k, float("inf") if block[k] is None else float(block[k]))
        self.worst_member: int = int(block["worst_member"])
        self.worst_member_label: str = block["worst_member_label"]
        self.switching_times = np.asarray(switching_times, dtype=float)
        self.values = np.asarray(values, dtype=float)
        self.trajectories: Optional[list] = (
            None if trajectories is None else [Trajectory(t, x) for t, x in trajectories]
        )
        self.nominal: Optional[Ensemble] = None
        self.worst_error_reduction: Optional[float] = None
        if "nominal" in block:
            nb = block["nominal"]
            self.nominal = Ensemble(
                nb, np.array(nb["switching_times_s"]), np.array(nb["values"]),
                nominal_trajectories, top=top,
            )
            r = block["worst_error_reduction"]
            self.worst_error_reduction = float("inf") if r is None else float(r)

    def __len__(self) -> int:
        return len(self.labels)

    def __repr__(self) -> str:
        return (
            f"pwc.Ensemble(members={len(self)}, objective={self.objective!r}, "
            f"worst_error={self.worst_error:.4g}, mean_error={self.mean_error:.4g})"
        )


class Result:
    """A solve's (or a simulation's) result: NumPy arrays and the report.

    ``switching_times`` (s, shape (sigma,)), ``values`` (shape (sigma + 1, m)), ``final_state``
    (shape (n,)), ``trajectory`` (``t`` (K,), ``x`` (K, n)), ``report`` (dict, = report.json).
    With an ``[ensemble]``, ``ensemble`` is an :class:`Ensemble` (every member under the
    schedule, and for a solve under the nominal member's own schedule), else None; the arrays
    above are then the nominal member's, under the ensemble schedule (as the report's top-level
    keys).
    """

    ok = True

    def __init__(self, d: dict) -> None:
        self._report_text = d["report"]
        self.switching_times: np.ndarray = d["switching_times"]
        self.values: np.ndarray = d["values"]
        self.final_state: np.ndarray = d["final_state"]
        self.trajectory = Trajectory(d["t"], d["x"])
        self._report: Optional[dict] = None
        self._ensemble_trajectories = d.get("ensemble_trajectories")
        self._nominal_ensemble_trajectories = d.get("nominal_ensemble_trajectories")
        self._ensemble: Optional[Ensemble] = None
        # Time spent in Rust for this solve (s), when it was solved in this process.
        self.rust_seconds: Optional[float] = d.get("rust_seconds")

    @property
    def ensemble(self) -> Optional[Ensemble]:
        """The ensemble's figures (an :class:`Ensemble`), or None without an ``[ensemble]``."""
        block = self.report.get("ensemble")
        if block is None:
            return None
        if self._ensemble is None:
            self._ensemble = Ensemble(
                block, self.switching_times, self.values,
                self._ensemble_trajectories, self._nominal_ensemble_trajectories,
            )
        return self._ensemble

    @property
    def report(self) -> dict:
        """The report (the keys of docs/report.md), as report.json has it."""
        if self._report is None:
            self._report = json.loads(self._report_text)
        return self._report

    @property
    def final_error_norm(self) -> float:
        return self.report["final_error_norm"]

    def __getstate__(self) -> dict:
        return {
            "report": self._report_text,
            "switching_times": self.switching_times,
            "values": self.values,
            "final_state": self.final_state,
            "t": self.trajectory.t,
            "x": self.trajectory.x,
            "ensemble_trajectories": self._ensemble_trajectories,
            "nominal_ensemble_trajectories": self._nominal_ensemble_trajectories,
        }

    def __setstate__(self, d: dict) -> None:
        self.__init__(d)

    def __repr__(self) -> str:
        return (
            f"pwc.Result(switchings={len(self.switching_times)}, "
            f"final_error_norm={self.report.get('final_error_norm')})"
        )


class Failure:
    """A problem of a batch that failed: ``kind`` ("ValueError" for bad input, "SolveError"),
    ``message`` (the CLI's), ``index`` (its slot). ``raise_()`` raises it."""

    ok = False

    def __init__(self, index: int, kind: str, message: str) -> None:
        self.index, self.kind, self.message = index, kind, message

    def raise_(self) -> None:
        raise (ValueError if self.kind == "ValueError" else SolveError)(self.message)

    def __reduce__(self):
        return (Failure, (self.index, self.kind, self.message))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Failure) and (self.index, self.kind, self.message) == (
            other.index,
            other.kind,
            other.message,
        )

    def __repr__(self) -> str:
        return f"pwc.Failure(index={self.index}, kind={self.kind!r}, message={self.message!r})"


def _with(problem: Problem, settings: dict) -> Problem:
    return problem.with_settings(**settings) if settings else problem


def solve(problem: Problem, switchings: Optional[int] = None, **settings: Any) -> Result:
    """Solves ``problem`` with ``switchings`` (default: the problem's) as ``pwc solve`` does.

    ``settings``: solver keys (step_s, starts, max_iter, seed) replacing the problem's. The GIL
    is released while solving.
    """
    p = _with(problem, settings)
    return Result(_pwc.solve(p._raw, switchings))


def simulate(
    problem: Problem, switching_times: Sequence[float], values: Any, **settings: Any
) -> Result:
    """Simulates a given PWC control (``switching_times`` in s, ``values`` of shape
    (sigma + 1, m)) as ``pwc simulate`` does: evaluated against the reference when the problem
    has one (errors, bounds), else only simulated."""
    p = _with(problem, settings)
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    return Result(
        _pwc.simulate(p._raw, [float(t) for t in switching_times], v.tolist())
    )


def sweep(problem: Problem, switchings: Sequence[int], **settings: Any) -> dict:
    """One solve per count (in parallel), as ``pwc sweep``: ``{sigma: Result or Failure}`` and
    the sweep report under the key ``"report"`` (= sweep.json)."""
    p = _with(problem, settings)
    text, items = _pwc.sweep(p._raw, [int(s) for s in switchings])
    out: dict = {}
    for i, (s, item) in enumerate(items):
        out[s] = Result(item) if isinstance(item, dict) else Failure(i, "SolveError", item)
    out["report"] = json.loads(text)
    return out


def _solve_slot(args) -> Union[Result, Failure]:
    """One task of a Dask batch: never raises, a failure is returned in its slot."""
    index, problem, switchings = args
    try:
        return solve(problem, switchings)
    except ValueError as e:
        return Failure(index, "ValueError", str(e))
    except SolveError as e:
        return Failure(index, "SolveError", str(e))


def batch(
    problems: Sequence[Problem],
    client: Any = None,
    switchings: Union[int, Sequence[Optional[int]], None] = None,
) -> list:
    """Solves many problems: a list of ``Result`` or ``Failure`` in the problems' order.

    With a ``dask.distributed.Client``, one task per problem (``client.map``); a failing problem
    is a ``Failure`` in its slot and the others go on. Without, in this process in parallel
    (Rust threads, the GIL released). ``switchings``: one count for all, one per problem, or
    None (each problem's own).
    """
    problems = list(problems)
    if switchings is None or isinstance(switchings, int):
        sw = [switchings] * len(problems)
    else:
        sw = list(switchings)
        if len(sw) != len(problems):
            raise ValueError("switchings: give one count for all or one per problem")
    if client is None:
        out = _pwc.solve_many([p._raw for p in problems], sw)
        return [
            Result(payload) if ok else Failure(i, payload[0], payload[1])
            for i, (ok, payload) in enumerate(out)
        ]
    futures = client.map(_solve_slot, list(zip(range(len(problems)), problems, sw)), pure=False)
    return client.gather(futures)


def load_manifest(path: Union[str, os.PathLike]) -> list:
    """The problems of a ``pwc batch`` manifest, in job order (each with its [grid] keys set)."""
    return [
        Problem._from_text(text, file, dir, None)
        for text, file, dir, _ in _pwc.manifest_jobs(os.fspath(path))
    ]
