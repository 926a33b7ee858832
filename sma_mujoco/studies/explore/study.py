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
queued again (:func:`requeue`: the parameters it had drawn or was queued with), so it
is neither counted as completed nor lost.  A trial that a live process runs is never
failed by another:

* with a SQLite storage, every process that uses the study (each run and each of its
  workers) holds a shared lock on a file beside the database (:class:`StudyLock`;
  the kernel drops it when the process dies, SIGKILL included).  A run that starts
  and gets the lock exclusively is the study's only user: every RUNNING trial it
  finds is lost (also one killed before its worker could record itself) and failed
  while it holds the lock alone;
* otherwise, on this host, a RUNNING trial whose worker process (recorded in the
  trial) no longer exists is failed at once;
* anywhere else (another machine, a Ray node), Optuna's heartbeat: a trial that has
  not beaten for :data:`GRACE_S` is failed by the next worker that starts a trial.

Ctrl-C fails the trials in flight (Optuna records an interrupted trial as FAIL),
queues their designs again and stops; nothing completed is lost.

**Concurrent runs.**  Several runs may share one study (the same command twice, on one
machine or many).  The first to create the schema and the study does it alone (a SQLite
file: under its lock; a server: the others wait for the study's config to appear);
``--trials`` stays the study's total: a trial that finds the budget already made by
the completed trials and the running ones that started before it is dropped (PRUNED,
``surplus``; a queued design goes back to the queue) and its process stops.  Every
trial draws its design with its own sampler seed, derived from the study's seed and
the trial's number (:func:`trial_seed`): two processes never repeat each other's
draws, and one worker draws the same trials for the same seed.

**Workers.**  ``--workers W`` starts W processes (``spawn``: MuJoCo's callbacks and
numba's state are per process; threads would not help, the simulation loops hold
the GIL), each with its own sampler on the shared study — the standard Optuna
pattern, which is also how several machines join (same ``--storage`` and
``--study``).  ``--backend ray`` runs the same worker loop as Ray tasks.  A worker
dies with its parent at once (SIGKILL from the kernel, or its watchdog): its trial
stays RUNNING and is recovered by the next run, as above.  ``sma_mujoco.studies.parallel``'s pool is not used for them: it is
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
from datetime import datetime
from pathlib import Path
from typing import Callable

from sma_mujoco import interrupts
from sma_mujoco.studies.parallel import die_with_parent, prepare_worker
from sma_mujoco.studies.explore.config import ConfigError, ExploreConfig
from sma_mujoco.studies.explore.design import params_of, study_design, suggest

HEARTBEAT_S = 30   # a running trial records a heartbeat this often
GRACE_S = 120      # ... and is stale after this long without one
MAX_RETRY = 2      # a design whose trial was lost is queued again at most this often
SQLITE_TIMEOUT_S = 60  # several worker processes on one SQLite file wait for its lock
CREATE_WAIT_S = 10     # a run that finds a study being created by another waits this long for its config
RUN_ATTRS = ("worker", "error")  # a trial's attributes that belong to the process that ran it, not the design


class StorageError(RuntimeError):
    """The study database failed while the run used it (a full disk, a lost server): one line."""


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


def open_storage(url: str, attempts: int = 5):
    """Optuna's RDB storage of ``url`` (its schema created when the database is new).  Two
    processes creating the schema at once: the one that loses the race (a duplicate
    ``alembic_version`` row, a table that now exists) opens it again."""
    import sqlalchemy.exc

    optuna = _optuna()
    kwargs = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}} if url.startswith("sqlite") else {}
    try:
        for attempt in range(attempts):
            try:
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=kwargs, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                    heartbeat_stale_trial_callback=requeue)
            except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.OperationalError) as exc:
                racing = isinstance(exc, sqlalchemy.exc.IntegrityError) or "already exists" in str(exc)
                if not racing or attempt == attempts - 1:
                    raise
                time.sleep(0.2 * (attempt + 1))
    except ImportError as exc:
        raise ConfigError(f"--storage {display_url(url)}: the database driver is missing ({exc})") from None
    except Exception as exc:  # noqa: BLE001  (sqlalchemy: a malformed URL, a server that does not answer)
        raise ConfigError(f"--storage {display_url(url)}: cannot open the study database: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0]}") from None


def storage_failure(exc: BaseException) -> str | None:
    """What the database said, when ``exc`` is the storage failing (SQLAlchemy's error, or
    Optuna's wrapping of it: "invalid data ... exceeding max length" for a full disk); else None."""
    import sqlalchemy.exc

    optuna = _optuna()
    if isinstance(exc, ConfigError):   # already the user's line
        return None
    seen, e = [], exc
    while e is not None and e not in seen:
        seen.append(e)
        e = e.__cause__ or (None if e.__suppress_context__ else e.__context__)
    db = [e for e in seen if isinstance(e, sqlalchemy.exc.DBAPIError) and e.orig is not None]
    if db:
        orig = db[-1].orig
        return f"the study database failed: {type(orig).__name__}: {' '.join(str(orig).split())}"
    if any(isinstance(e, optuna.exceptions.StorageInternalError) for e in seen):
        return f"the study database failed: {type(seen[-1]).__name__}: {' '.join(str(seen[-1]).split())}"
    return None


def requeue(study, trial) -> bool:
    """Queue a lost or interrupted trial's design again: a WAITING trial with the parameters it
    had drawn and the ones it was queued with, its attributes but not those of the process that
    ran it (:data:`RUN_ATTRS`), ``failed_trial`` naming the original; at most :data:`MAX_RETRY`
    times per design.  Returns whether it was queued.  (Optuna's ``RetryHeartbeatStaleTrialCallback``
    copies the dead worker's pid into the copy, which then looks lost while a live worker runs it.)"""
    optuna = _optuna()
    system = {"failed_trial": trial.number, **trial.system_attrs}
    history = [*system.get("retry_history", []), trial.number]
    if len(history) > MAX_RETRY:
        return False
    system["retry_history"] = history
    study.add_trial(optuna.trial.create_trial(
        state=optuna.trial.TrialState.WAITING, params=trial.params, distributions=trial.distributions,
        user_attrs={k: v for k, v in trial.user_attrs.items() if k not in RUN_ATTRS}, system_attrs=system))
    return True


def _frozen(trial):
    """The stored state of a running ``optuna.Trial`` (its attributes and parameters as recorded)."""
    return next(t for t in trial.study.get_trials(deepcopy=False) if t.number == trial.number)


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` in a study seeded ``seed`` (a 32-bit integer)."""
    import numpy as np

    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def make_sampler(cfg: ExploreConfig, seed: int):
    """MOTPE (default) or NSGA-II, seeded per trial (:func:`trial_seed`); both read the constraints
    the objective sets on each trial."""
    optuna = _optuna()

    def build(trial_seed_: int):
        if cfg.study.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=trial_seed_, population_size=cfg.study.population)
        return optuna.samplers.TPESampler(seed=trial_seed_, multivariate=True, constant_liar=True,
                                          n_startup_trials=cfg.study.startup_trials)

    return _trial_seeded_class()(build, seed)


_TRIAL_SEEDED = []


def _trial_seeded_class():
    """The sampler class (made once, when Optuna is imported): Optuna's sampler, built anew for each
    trial with :func:`trial_seed`.  Both samplers keep nothing between trials but their random
    state; what they learn they read from the study's trials."""
    if _TRIAL_SEEDED:
        return _TRIAL_SEEDED[0]
    optuna = _optuna()

    class TrialSeededSampler(optuna.samplers.BaseSampler):
        def __init__(self, build: Callable, seed: int):
            self._build, self._seed = build, seed
            self._number, self._inner = None, build(seed)

        def _for(self, trial):
            if trial.number != self._number:
                self._number, self._inner = trial.number, self._build(trial_seed(self._seed, trial.number))
            return self._inner

        def infer_relative_search_space(self, study, trial):
            return self._for(trial).infer_relative_search_space(study, trial)

        def sample_relative(self, study, trial, search_space):
            return self._for(trial).sample_relative(study, trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study, trial):
            self._for(trial).before_trial(study, trial)

        def after_trial(self, study, trial, state, values):
            self._for(trial).after_trial(study, trial, state, values)

        def reseed_rng(self) -> None:
            self._inner.reseed_rng()

    _TRIAL_SEEDED.append(TrialSeededSampler)
    return TrialSeededSampler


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
        t_end = time.monotonic() + CREATE_WAIT_S
        while stored is None and set(study.user_attrs) <= {"objectives", "source"} and time.monotonic() < t_end:
            time.sleep(0.2)   # another run is creating it: its config is the last thing it stores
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
    study.set_user_attr("objectives", list(cfg.study.objectives))
    study.set_user_attr("source", str(cfg.source))
    baseline = params_of(study_design(cfg.space.controller[0], cfg.space.materials[150]), cfg.space)
    if baseline is not None:
        study.enqueue_trial(baseline, user_attrs={"baseline": True})
    study.set_user_attr("config", cfg.fingerprint())   # last: a study with its config is complete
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


class StudyLock:
    """Who uses a SQLite study: a lock on ``.NAME.lock`` beside the database file, held by
    every process that uses the study for as long as it does (the kernel drops it when the
    process dies, SIGKILL included).

    ``StudyLock(url)`` (a run): the lock exclusively when no other process holds it
    (:attr:`sole`: this run is the study's only user), else shared, waiting while a run
    that has it exclusively recovers its lost trials; :meth:`share` when that run has done
    so.  ``StudyLock(url, shared=True)`` (a worker of a run): shared.  For another storage
    (a server, an in-memory SQLite) it holds nothing and :attr:`sole` is False."""

    def __init__(self, storage_url: str, shared: bool = False):
        import fcntl

        self._fh, self.sole = None, False
        path = sqlite_path(storage_url)
        if path is None:
            return
        try:
            self._fh = open(path.with_name(f".{path.name}.lock"), "a")
        except OSError:  # no such directory: Optuna will say so
            return
        if not shared:
            try:
                fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                self.sole = True
                return
            except OSError:
                pass
        fcntl.flock(self._fh, fcntl.LOCK_SH)

    def share(self) -> None:
        """From exclusive to shared: other runs may now use the study."""
        import fcntl

        if self._fh is not None and self.sole:
            fcntl.flock(self._fh, fcntl.LOCK_SH)
            self.sole = False

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def sqlite_path(storage_url: str) -> Path | None:
    """The database file of a SQLite URL; None for an in-memory SQLite or another database."""
    from sqlalchemy.engine import make_url

    try:
        url = make_url(storage_url)
    except Exception:  # noqa: BLE001
        return None
    if not url.drivername.startswith("sqlite") or url.database in (None, "", ":memory:") or \
            (url.query.get("mode") == "memory"):
        return None
    return Path(url.database)


def in_memory(storage_url: str) -> bool:
    """A storage that only the process that opens it sees (SQLite in memory)."""
    from sqlalchemy.engine import make_url

    try:
        url = make_url(storage_url)
    except Exception:  # noqa: BLE001  (not a URL: open_storage says so)
        return False
    return url.drivername.startswith("sqlite") and (url.database in (None, "", ":memory:")
                                                     or url.query.get("mode") == "memory")


def recover_lost_trials(study, progress: Callable | None = None, sole_user: bool = False) -> list[int]:
    """Fail (and queue again) the RUNNING trials that no live process is running; returns their numbers.

    ``sole_user`` (this run holds its :class:`StudyLock` exclusively, so no other process
    uses the study): every RUNNING trial is lost, even one killed before its worker could
    record itself.  Otherwise: the trials whose recorded worker is on this host and no
    longer exists, and the heartbeat-stale ones anywhere."""
    optuna = _optuna()
    host = socket.gethostname()
    lost = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        w = t.user_attrs.get("worker") or {}
        mine_and_dead = w.get("host") == host and isinstance(w.get("pid"), int) and not _pid_alive(w["pid"])
        if sole_user or mine_and_dead:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
            requeue(study, t)   # what the storage's callback does for a heartbeat-stale trial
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

    def __init__(self, cfg: ExploreConfig, models_dir: "str | Path", progress: Callable | None = None,
                 target: int | None = None):
        self.cfg, self.models_dir, self.progress, self.target = cfg, str(models_dir), progress, target

    def __call__(self, trial):
        _signals["in_objective"] = True   # a stop signal now fails this trial (Optuna records FAIL)
        try:
            if _stopping():
                raise KeyboardInterrupt
            trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
            if self.target is not None and self._surplus(trial):
                self._drop(trial)
            return self._measure(trial)
        except KeyboardInterrupt:
            requeue(trial.study, _frozen(trial))   # the design in flight is measured on resume, as after a SIGKILL
            raise
        except Exception:
            if not _stopping():
                raise
            # the stop reached a library call that turned it into its own error: still a stop
            requeue(trial.study, _frozen(trial))
            raise KeyboardInterrupt from None
        finally:
            _signals["in_objective"] = False

    def _surplus(self, trial) -> bool:
        """Whether the budget is already made without ``trial``: the completed trials and the
        running ones that started before it (any process; the trial number breaks a tie)."""
        optuna = _optuna()
        state = optuna.trial.TrialState
        trials = trial.study.get_trials(deepcopy=False, states=(state.COMPLETE, state.RUNNING))
        me = next(t for t in trials if t.number == trial.number)

        def started(t):
            return (t.datetime_start or datetime.max, t.number)

        ahead = sum(1 for t in trials if t.state == state.COMPLETE or
                    (t.number != me.number and started(t) < started(me)))
        return ahead >= self.target

    def _drop(self, trial):
        """A surplus trial: its queued design (if it was one) back in the queue, the trial PRUNED
        with ``surplus`` set; the worker stops after it (:func:`_stop_if_asked`)."""
        optuna = _optuna()
        frozen = _frozen(trial)
        if "fixed_params" in frozen.system_attrs:
            trial.study.add_trial(optuna.trial.create_trial(
                state=optuna.trial.TrialState.WAITING, params=frozen.params, distributions=frozen.distributions,
                user_attrs={k: v for k, v in frozen.user_attrs.items() if k not in RUN_ATTRS},
                system_attrs=frozen.system_attrs))
        trial.set_user_attr("surplus", True)
        raise optuna.TrialPruned(f"the study has its {self.target} trials without this one")

    def _measure(self, trial):
        from sma_mujoco.studies.explore.evaluate import evaluate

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
        for k, v in res["constraints"].items():   # the fixed ones (evaluate.CONSTRAINTS), then the config's
            trial.set_constraint(k, v)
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


# A worker's stop request (SIGTERM from its parent): inside the objective it raises KeyboardInterrupt,
# which Optuna turns into a FAILed trial before re-raising it; anywhere else (Optuna asking or telling,
# where an exception could leave a trial half-recorded) it only sets the flag, and the worker stops
# after that trial (the callback below).
_signals = {"in_objective": False, "stop": False}


def _stopping() -> bool:
    """A stop was asked: this worker's SIGTERM, or sma-finger's Ctrl-C/SIGTERM (one worker, in-process)."""
    return _signals["stop"] or interrupts.requested()


def _interrupt(signum, frame):
    _signals["stop"] = True
    if _signals["in_objective"]:
        raise KeyboardInterrupt


def _stop_if_asked(study, trial) -> None:
    if _signals["stop"] or trial.user_attrs.get("surplus"):
        study.stop()


def optimize(spec: WorkerSpec, callbacks=(), progress: Callable | None = None) -> None:
    """One worker's loop: trials on the shared study until its share or the target is reached."""
    optuna = _optuna()

    prepare_worker()
    lock = StudyLock(spec.storage_url, shared=True)   # this process uses the study: no run may fail its trials
    try:
        study = optuna.load_study(study_name=spec.study_name, storage=open_storage(spec.storage_url),
                                  sampler=make_sampler(spec.cfg, spec.seed))
        stop = optuna.study.MaxTrialsCallback(spec.target, states=(optuna.trial.TrialState.COMPLETE,))
        study.optimize(Objective(spec.cfg, spec.models_dir, progress, spec.target), n_trials=spec.n_trials,
                       catch=(Exception,), callbacks=[stop, _stop_if_asked, *callbacks])
    finally:
        lock.close()


def worker_main(spec: WorkerSpec) -> int:
    """Entry point of a worker process (local backend) or a Ray task."""
    if spec.parent_pid:
        # SIGKILL from the kernel (or the watchdog) the moment the run is gone: no cleanup to wait for,
        # the trial stays RUNNING and the next run queues its design again (recover_lost_trials)
        die_with_parent(spec.parent_pid)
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

