"""The Optuna study: storage, sampler, resume, workers.

**Sampler.**  The default is Optuna's TPE in its multi-objective form (MOTPE,
``TPESampler(multivariate=True, constraints_func=...)``).  A trial here is a few
seconds of simulation (tens of seconds when it needs a new bundle identification)
and a study has tens to hundreds of trials: TPE models the good and the bad regions
from the first ~10 random trials on, where NSGA-II needs several generations of a
population (its default is 50) before selection does anything.  TPE also handles the
mixed space (integers, stepped floats, categoricals) natively, takes Optuna's
constraints (``Trial.set_constraint``, Optuna 5's form of the samplers'
``constraints_func``: infeasible trials rank below every feasible one), and with
``constant_liar`` does not propose the same design twice to parallel workers.
NSGA-II stays available (``[study] sampler = "nsga2"``) for large budgets.

**Storage and resume.**  Trials live in an Optuna RDB storage: SQLite under the run
directory by default (``OUT/study.db``), any SQLAlchemy URL with ``--storage``
(PostgreSQL for several machines).  A study is created once and loaded afterwards
(the config's fingerprint is stored with it: resuming with another design space,
evaluation or objectives is refused).  ``--trials N`` is the number of *completed*
trials the study should have; a rerun tops it up.  A trial whose process was killed
stays RUNNING in the database; on restart it is found and failed, and its design
queued again (``RetryHeartbeatStaleTrialCallback``), so it is neither counted as
completed nor lost:

* with the default SQLite storage, a run holds a lock beside the database file; a
  run that gets it is the study's only user, and every RUNNING trial it finds is
  lost (also one killed before its worker could record itself) and failed at once;
* otherwise, on this host, a RUNNING trial whose worker process (recorded in the
  trial) no longer exists is failed at once;
* anywhere else (another machine, a Ray node), Optuna's heartbeat: a trial that has
  not beaten for :data:`GRACE_S` is failed by the next worker that starts a trial.

Ctrl-C fails the trials in flight (Optuna records an interrupted trial as FAIL),
queues their designs again and stops; nothing completed is lost.

**Workers.**  ``--workers W`` starts W processes (``spawn``: MuJoCo's callbacks and
numba's state are per process; threads would not help, the simulation loops hold
the GIL), each with its own sampler (seed + k) on the shared study — the standard
Optuna pattern, which is also how several machines join (same ``--storage`` and
``--study``).  ``--backend ray`` runs the same worker loop as Ray tasks.  A worker
dies with its parent.  ``sma_mujoco.studies.parallel``'s pool is not used for them: it is
made for many short cases (its workers ignore Ctrl-C and closing it waits for the
running cases), while a study worker is one long loop that must stop when the run
is interrupted; the workers do share its per-process preparation
(``parallel.prepare_worker``).  One worker (the default) runs in this process and is
deterministic: the same seed and budget give the same trials.
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sma_mujoco.studies.explore.config import ConfigError, ExploreConfig
from sma_mujoco.studies.explore.design import params_of, study_design, suggest

HEARTBEAT_S = 30   # a running trial records a heartbeat this often
GRACE_S = 120      # ... and is stale after this long without one
MAX_RETRY = 2      # a design whose trial was lost is queued again at most this often
SQLITE_TIMEOUT_S = 60  # several worker processes on one SQLite file wait for its lock


def _optuna():
    import optuna

    # ERROR: a failed trial's error is kept with the trial and summarised at the end of the run; Optuna's
    # own warning would print a traceback per trial (an interrupted one included) between the progress lines
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def default_storage(out: Path) -> str:
    return f"sqlite:///{Path(out).resolve() / 'study.db'}"


def display_url(url: str) -> str:
    """The storage URL without its password (for output files and messages)."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001  (not an SQLAlchemy URL: Optuna will say so)
        return url


def open_storage(url: str):
    optuna = _optuna()
    kwargs = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}} if url.startswith("sqlite") else {}
    try:
        return optuna.storages.RDBStorage(
            url, engine_kwargs=kwargs, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
            heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY))
    except ImportError as exc:
        raise ConfigError(f"--storage {display_url(url)}: the database driver is missing ({exc})") from None
    except Exception as exc:  # noqa: BLE001  (sqlalchemy: a malformed URL, a server that does not answer)
        raise ConfigError(f"--storage {display_url(url)}: cannot open the study database: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0]}") from None


def _requeue(trial) -> None:
    """Queue an interrupted trial's design again (the parameters it had drawn), as for a lost one."""
    optuna = _optuna()
    frozen = next(t for t in trial.study.get_trials(deepcopy=False) if t.number == trial.number)
    optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY)(trial.study, frozen)


def make_sampler(cfg: ExploreConfig, seed: int):
    """MOTPE (default) or NSGA-II; both read the constraints the objective sets on each trial."""
    optuna = _optuna()
    if cfg.study.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=cfg.study.population)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                      n_startup_trials=cfg.study.startup_trials)


def study_name(cfg: ExploreConfig, name: str | None) -> str:
    return name or cfg.study.name or Path(cfg.source).stem


def open_study(cfg: ExploreConfig, storage_url: str, name: str, seed: int, progress: Callable | None = None):
    """Create the study, or load it when it exists (refusing one made with another config).

    ``create_study(load_if_exists=False)`` first, ``load_study`` on ``DuplicatedStudyError``:
    the same as ``load_if_exists=True``, but this process knows whether it created the study,
    and only the creator queues the baseline (a unique name in the database decides)."""
    optuna = _optuna()
    storage = open_storage(storage_url)
    sampler = make_sampler(cfg, seed)
    try:
        study = optuna.create_study(storage=storage, study_name=name, directions=cfg.study.directions,
                                    sampler=sampler, load_if_exists=False)
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
        stored = study.user_attrs.get("config")
        if stored is None:
            raise ConfigError(f"study {name!r} in {display_url(storage_url)} was not made by sma-finger explore; "
                              "choose another --study") from None
        if stored != cfg.fingerprint():
            raise ConfigError(f"{cfg.source}: study {name!r} in {display_url(storage_url)} was made with another "
                              f"config ({_first_difference(stored, cfg.fingerprint())}); resume it with that config, "
                              "or start a new study (--study NAME or another --out)") from None
        if study.metric_names is None:  # made before the objectives were named
            study.set_metric_names(list(cfg.study.objectives))
        return study, False
    # the objectives by name, for Optuna's CLI and optuna-dashboard (else "values_0", "values_1", …)
    study.set_metric_names(list(cfg.study.objectives))
    study.set_user_attr("config", cfg.fingerprint())
    study.set_user_attr("objectives", list(cfg.study.objectives))
    study.set_user_attr("source", str(cfg.source))
    baseline = params_of(study_design(cfg.space.controller[0], cfg.space.materials[150]), cfg.space)
    if baseline is not None:
        study.enqueue_trial(baseline, user_attrs={"baseline": True})
    return study, True


def _first_difference(a, b, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
    return f"{path}: stored {a!r}, now {b!r}"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def sole_user_lock(storage_url: str):
    """For a SQLite storage: an exclusive lock beside the database file, held while this run
    lasts (the kernel drops it when the process dies, SIGKILL included).  Returns the open
    lock file, or None when another run holds it or the storage is not a local SQLite file."""
    import fcntl

    from sqlalchemy.engine import make_url

    try:
        url = make_url(storage_url)
    except Exception:  # noqa: BLE001
        return None
    if not url.drivername.startswith("sqlite") or url.database in (None, "", ":memory:"):
        return None
    try:
        fh = open(Path(url.database).with_name(f".{Path(url.database).name}.lock"), "w")
    except OSError:  # no such directory: Optuna will say so
        return None
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return None
    return fh


def recover_lost_trials(study, progress: Callable | None = None, sole_user: bool = False) -> list[int]:
    """Fail (and queue again) the RUNNING trials that no live process is running; returns their numbers.

    ``sole_user`` (this run holds :func:`sole_user_lock` of a SQLite storage, so no other
    process uses the study): every RUNNING trial is lost, even one killed before its worker
    could record itself.  Otherwise: the trials whose recorded worker is on this host and no
    longer exists, and the heartbeat-stale ones anywhere."""
    optuna = _optuna()
    host = socket.gethostname()
    lost = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        w = t.user_attrs.get("worker") or {}
        mine_and_dead = w.get("host") == host and isinstance(w.get("pid"), int) and not _pid_alive(w["pid"])
        if sole_user or mine_and_dead:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
            # what the storage's callback does for a heartbeat-stale trial: the same design, WAITING
            optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY)(study, t)
            lost.append(t.number)
    before = {t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))}
    optuna.storages.fail_stale_trials(study)   # heartbeat-stale: failed and queued again by the storage's callback
    lost += sorted({t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))}
                   - before - set(lost))
    if lost and progress:
        progress(f"trial(s) {lost} were left running by a process that is gone: marked failed, "
                 "their designs queued again")
    return lost


def count(study, *states: str) -> int:
    optuna = _optuna()
    return len(study.get_trials(deepcopy=False, states=tuple(getattr(optuna.trial.TrialState, s) for s in states)))


# ----------------------------------------------------------------------------- the objective
class Objective:
    """``trial → objective values``: draw a design, measure it, store everything as user attrs."""

    def __init__(self, cfg: ExploreConfig, models_dir: "str | Path", progress: Callable | None = None):
        self.cfg, self.models_dir, self.progress = cfg, str(models_dir), progress

    def __call__(self, trial):
        _signals["in_objective"] = True   # a stop signal now fails this trial (Optuna records FAIL)
        try:
            if _signals["stop"]:
                raise KeyboardInterrupt
            return self._measure(trial)
        except KeyboardInterrupt:
            _requeue(trial)   # the design in flight is measured on resume, as after a SIGKILL
            raise
        finally:
            _signals["in_objective"] = False

    def _measure(self, trial):
        from sma_mujoco.studies.explore.evaluate import CONSTRAINTS, evaluate

        trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        design = suggest(trial, self.cfg.space)
        trial.set_user_attr("design", design.to_json())
        trial.set_user_attr("controller", design.controller)
        try:
            res = evaluate(design, self.cfg.evaluation, self.cfg.constraints, self.models_dir, self.progress)
        except Exception as exc:
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
            raise
        # Optuna's constraints (≤ 0 met): Trial.set_constraint is what Optuna 5 has in place of the
        # samplers' constraints_func (deprecated in 5.0); TPE and NSGA-II rank an infeasible trial
        # below every feasible one by the sum of its violations, and study.best_trials skips it
        for k in CONSTRAINTS:
            trial.set_constraint(k, res["constraints"][k])
        trial.set_user_attr("objectives", res["objectives"])
        trial.set_user_attr("constraints", res["constraints"])
        trial.set_user_attr("feasible", res["feasible"])
        trial.set_user_attr("measured", res["measured"])
        return tuple(res["objectives"][k] for k in self.cfg.study.objectives)


# ----------------------------------------------------------------------------- workers
@dataclass(frozen=True)
class WorkerSpec:
    cfg: ExploreConfig
    storage_url: str
    study_name: str
    models_dir: str
    seed: int
    n_trials: int        # trials this worker may start
    target: int          # completed trials at which every worker stops
    parent_pid: int = 0
    index: int = 0       # worker number (its messages say which)


def _die_with_parent(parent_pid: int) -> None:
    """SIGTERM this process when its parent dies (Linux), so no worker outlives a killed run."""
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    if parent_pid and os.getppid() != parent_pid:   # the parent died before prctl
        os._exit(1)


# A worker's stop request (SIGTERM from its parent): inside the objective it raises KeyboardInterrupt,
# which Optuna turns into a FAILed trial before re-raising it; anywhere else (Optuna asking or telling,
# where an exception could leave a trial half-recorded) it only sets the flag, and the worker stops
# after that trial (the callback below).
_signals = {"in_objective": False, "stop": False}


def _interrupt(signum, frame):
    _signals["stop"] = True
    if _signals["in_objective"]:
        raise KeyboardInterrupt


def _stop_if_asked(study, trial) -> None:
    if _signals["stop"]:
        study.stop()


def optimize(spec: WorkerSpec, callbacks=(), progress: Callable | None = None) -> None:
    """One worker's loop: trials on the shared study until its share or the target is reached."""
    optuna = _optuna()
    from sma_mujoco.studies.parallel import prepare_worker

    prepare_worker()
    study = optuna.load_study(study_name=spec.study_name, storage=open_storage(spec.storage_url),
                              sampler=make_sampler(spec.cfg, spec.seed))
    stop = optuna.study.MaxTrialsCallback(spec.target, states=(optuna.trial.TrialState.COMPLETE,))
    study.optimize(Objective(spec.cfg, spec.models_dir, progress), n_trials=spec.n_trials, catch=(Exception,),
                   callbacks=[stop, _stop_if_asked, *callbacks])


def worker_main(spec: WorkerSpec) -> int:
    """Entry point of a worker process (local backend) or a Ray task."""
    if spec.parent_pid:
        _die_with_parent(spec.parent_pid)
    signal.signal(signal.SIGTERM, _interrupt)
    if spec.parent_pid:
        signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C reaches the parent, which stops the workers

    def say(msg: str) -> None:  # a bundle identification, say: the parent's bar does not know
        print(f"[{time.strftime('%H:%M:%S')}] worker {spec.index}: {msg}", file=sys.stderr, flush=True)

    try:
        if not _signals["stop"]:   # stopped while starting up: no trial to fail
            optimize(spec, progress=say)
    except KeyboardInterrupt:
        return 130
    except BaseException as exc:  # noqa: BLE001  (one line, not a worker's traceback between the parent's lines)
        say(f"stopped by {type(exc).__name__}: {exc}")
        return 1
    return 130 if _signals["stop"] else 0


def shares(n: int, workers: int) -> list[int]:
    return [n // workers + (1 if k < n % workers else 0) for k in range(workers)]


def run_local_workers(specs: list[WorkerSpec], poll: Callable[[], None], poll_s: float = 2.0) -> list[int]:
    """Run the worker processes; ``poll()`` between checks (progress).  On Ctrl-C/SIGTERM,
    stop the workers (their running trials are failed, not left running) and re-raise."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=worker_main, args=(s,), name=f"explore-worker-{k}", daemon=False)
             for k, s in enumerate(specs)]
    try:
        for p in procs:
            p.start()
        while any(p.is_alive() for p in procs):
            poll()
            for p in procs:
                p.join(timeout=poll_s / len(procs))
        poll()
        return [p.exitcode for p in procs]
    except BaseException:
        for p in procs:
            if p.is_alive():
                os.kill(p.pid, signal.SIGTERM)
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
                p.join()
        raise


def run_ray_workers(specs: list[WorkerSpec], poll: Callable[[], None], address: str | None,
                    poll_s: float = 2.0) -> list[int]:
    """The same worker loop as Ray tasks (a local Ray with one CPU per worker, or a cluster)."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'sma_mujoco[ray]' (or pip install ray)") from None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=len(specs), include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=0)(worker_main)
    refs = [task.remote(s) for s in specs]
    try:
        pending = list(refs)
        while pending:
            poll()
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=poll_s)
        poll()
        return [int(v) for v in ray.get(refs)]
    except BaseException:
        for r in refs:
            ray.cancel(r)   # a KeyboardInterrupt in the task: Optuna fails its running trial
        raise

