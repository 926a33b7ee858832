"""Running a sweep: one case, the identifications it needs, the scheduler.

:func:`check_cases` is what the command runs first: every case resolved and
checked, the sweep refused before a file is made if one cannot run.
:func:`run_sweep` expands a config, skips the cases the store has finished
(:mod:`sma_mujoco.studies.sweep.store`), turns the cases whose values the model
rejects into error rows at once (a library caller's sweep) and fans the others out over a
:class:`sma_mujoco.studies.parallel.Pool`.  A bundle with neither a shipped nor a
cached controller model is identified once, first in the queue, into
``OUT/identifications/`` (:mod:`sma_mujoco.studies.artifacts`); the cases that do not need
it run beside it, those that do follow it.
"""
from __future__ import annotations

import functools
import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sma_mujoco.io import jsonable
from sma_mujoco.studies import artifacts, parallel
from sma_mujoco.studies.sweep.cases import case_label, expand, resolve
from sma_mujoco.studies.sweep.config import CASE_TABLES, ConfigError, SweepConfig
from sma_mujoco.studies.sweep.store import ResultStore, finished_rows, make_row


# ----------------------------------------------------------------------------- one case
def run_case(case: dict, models_dir: "str | None" = None) -> dict:
    """One grip cycle of a sweep case → ``{"metrics": summary row, "resolved": the model's settings}``."""
    from sma_mujoco.studies import rollout

    r = resolve(case)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trace, cycle = rollout.run_episode(case["posture"], case["pace"], r.kind, seed=case["seed"],
                                           params=r.params, options=r.options,
                                           identifications=artifacts.load_bundle_identifications(r.params, models_dir),
                                           disturbance=r.disturbance if r.disturbance.active else None, **r.task)
    metrics = rollout.summarize(trace, cycle, case["posture"], case["pace"], r.kind)
    for k in ("posture", "pace", "controller"):
        metrics.pop(k, None)
    metrics.update(rollout.wire_temperature_check(metrics["max_wire_temp_c"], r.params.material))
    out = {"metrics": metrics, "resolved": r.to_dict()}
    if caught:
        out["warnings"] = summarize_warnings(caught)
    return jsonable(out)


def summarize_warnings(caught) -> str:
    """The warnings of one case, each distinct one once with its count: ``"Kind: text (x3); ..."``."""
    counts: dict[str, int] = {}
    for w in caught:
        text = f"{w.category.__name__}: {' '.join(str(w.message).split())}"
        counts[text] = counts.get(text, 0) + 1
    return "; ".join(t + (f" (x{n})" if n > 1 else "") for t, n in counts.items())


def identify_job(job: dict) -> str:
    """Identify one finger bundle into the sweep's model cache (atomic write)."""
    artifacts.identify_bundle(job["joint"], job["wires"], material=job["material"], out=Path(job["out"]))
    return job["out"]


def check_cases(config: SweepConfig, cases: list[dict], workers: int = 1) -> None:
    """Refuse the sweep (:class:`ConfigError`, naming the file, the case and the key) if a case
    holds a value the model rejects (:func:`resolve`: 60 wires in a 52-wire module, a negative
    gear, an unknown material, an ambient outside the model's range) or a grip cycle the rollout
    could not run (:func:`rollout.check_episode`: its durations, its controller rate, a trace that
    would not fit in memory with ``workers`` cases at once).  Nothing is built or run; each
    distinct set of case tables is resolved once."""
    from sma_mujoco.studies import rollout

    # the cases of one grid point share their table objects (``expand``): keyed by identity, a
    # 360,000-case grid resolves its 3,000 points, not every case (an empty table is no key)
    resolved: dict[tuple, tuple] = {}
    episodes: set[tuple] = set()
    for case in cases:
        key = tuple(id(case[t]) if case.get(t) else None for t in CASE_TABLES)
        try:
            if key not in resolved:
                r = resolve(case)
                resolved[key] = (r, json.dumps(r.task, sort_keys=True))
            r, task = resolved[key]
            episode = (case["posture"], case["pace"], task, r.options.rate_hz)
            if episode not in episodes:
                rollout.check_episode(case["posture"], case["pace"], params=r.params, options=r.options,
                                      keys="task.", workers=workers, **r.task)
                episodes.add(episode)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{config.source}: {case_label(case)}: {_keyed(exc)}") from None


def _keyed(exc: Exception) -> str:
    """The model's message with the sweep's key for the settings it names by their own name."""
    text = " ".join(str(exc).split())
    for own, key in (("rate_hz", "controller.options.rate_hz"), ("ControllerOptions.", "controller.options."),
                     ("wires[", "design.wires["), ("gear[", "design.gear["), ("material ", "design.material "),
                     ("init_noise_deg", "task.init_noise_deg")):
        if text.startswith(own):
            return key + text[len(own):]
    return text


# ----------------------------------------------------------------------------- the sweep
@dataclass
class SweepSummary:
    cases: int
    skipped: int          # finished before this run
    ok: int = 0
    error: int = 0
    identified: int = 0   # bundles identified by this run
    wall_s: float = 0.0
    out: str = ""


def _progress_line(n: int, total: int, row: dict, t0: float, case: dict) -> str:
    elapsed = time.perf_counter() - t0
    eta = elapsed / n * (total - n)
    if row["status"] == "ok":
        m = row["metrics"]
        form = m.get("formation_time_s")
        rmse = m.get("rmse_deg", {})
        what = (f"form {'never' if form is None else f'{form:.2f} s'}, "
                f"RMSE {sum(rmse.values()) / max(len(rmse), 1):.1f} deg, Tmax {m.get('max_wire_temp_c', float('nan')):.0f} C")
        if m.get("over_safe_temp"):
            what += f" (WARNING: above the wires' safe {m['safe_wire_temp_c']:.0f} C)"
        if row.get("warnings"):
            what += f"; {row['warnings'].count('; ') + 1} warning(s): {row['warnings']}"
    else:
        what = f"ERROR {row['error']}"
    return (f"[{n}/{total}] {row['case_id']} {case_label(case)}: {what} "
            f"({row['wall_s']:.1f} s; {elapsed:.0f} s elapsed, ~{eta:.0f} s left)")


def run_sweep(config: SweepConfig, out: "str | Path", workers: int | None = None, backend: str = "local",
              address: str | None = None, progress: Callable[[str], None] | None = None,
              retry_errors: bool = False, only: Callable[[dict], bool] | None = None,
              bar=None) -> SweepSummary:
    """Run the config's unfinished cases into ``out``; see the module docstring.

    ``only``: run just the cases it accepts (the others stay unfinished).  ``bar``: a
    :class:`sma_mujoco.progress.Progress` advanced by one per finished case.
    """
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    cases = expand(config)
    out = Path(out)
    with ResultStore(out) as store:
        if store.repaired:
            say(f"{store.jsonl_path}: dropped a half-written last line (its case runs again)")
        done = store.done(retry_errors)
        todo = [c for c in cases if c["id"] not in done and (only is None or only(c))]
        summary = SweepSummary(len(cases), sum(c["id"] in done for c in cases), out=str(out))
        say(f"sweep {config.source}: {len(cases)} cases, {summary.skipped} finished before, {len(todo)} to run "
            f"-> {out}")
        if bar is not None:
            bar.reset_total(len(todo))
        n = 0

        def record(case, row):
            nonlocal n
            n += 1
            store.append(row)
            if row["status"] == "ok":
                summary.ok += 1
            else:
                summary.error += 1
            if bar is not None:
                bar.advance(1)
            say(_progress_line(n, len(todo), row, t0, case))

        # values the model rejects: error rows now, nothing to fan out
        runnable = []
        for case in todo:
            try:
                runnable.append((case, resolve(case)))
            except (ValueError, TypeError) as exc:
                record(case, make_row(case, "error", error=f"{type(exc).__name__}: {exc}"))
        if runnable:
            _fan_out(runnable, out / "identifications", workers, backend, address, record, say, summary)
    summary.wall_s = time.perf_counter() - t0
    return summary


def sweep_job(job: dict, models_dir: str) -> dict | str:
    """A worker's unit of a sweep: a case, or ``{"identify": ...}`` (one bundle model)."""
    if "identify" in job:
        return identify_job(job["identify"])
    return run_case(job, models_dir)


def _fan_out(runnable, models_dir: Path, workers, backend, address, record, say, summary) -> None:
    """Run the cases; each bundle with neither a shipped nor a cached controller model is
    identified once, first in the queue, while the cases that do not need it already run.
    The cases that need it follow; if its identification failed, they are error rows."""
    missing = sorted({k for _, r in runnable for k in r.bundles if not artifacts.identification_path(*k, models_dir).exists()},
                     key=lambda k: (k[0], k[1], k[2].key))
    needs = [(c, [k for k in r.bundles if k in missing]) for c, r in runnable]
    first = [{"identify": {"joint": j, "wires": n, "material": m,
                           "out": str(artifacts.identification_path(j, n, m, models_dir))}} for j, n, m in missing]
    first += [c for c, ks in needs if not ks]
    if missing:
        models_dir.mkdir(parents=True, exist_ok=True)
        say(f"identifying {len(missing)} bundle model(s) into {models_dir}: "
            + ", ".join(f"{j.upper()} {n} x {m.key}" for j, n, m in missing))
    failed = {}

    def take(res: parallel.CaseResult, job: dict) -> None:
        if "identify" not in job:
            record(job, make_row(job, res.status, res.value, res.error, res.traceback, res.wall_s, res.worker))
            return
        j, n, m = (job["identify"][k] for k in ("joint", "wires", "material"))
        if res.ok:
            summary.identified += 1
            say(f"identified the {j.upper()} bundle ({n} x {m.key}) in {res.wall_s:.1f} s")
        else:
            failed[(j, n, m)] = f"identifying the {j.upper()} bundle ({n} x {m.key}) failed: {res.error}"
            say(failed[(j, n, m)])

    fn = functools.partial(sweep_job, models_dir=str(models_dir))
    with parallel.Pool(workers, backend, address) as pool:
        for res in pool.imap(fn, first):
            take(res, first[res.index])
        then = []
        for case, ks in needs:
            if not ks:
                continue
            bad = [failed[k] for k in ks if k in failed]
            if bad:
                record(case, make_row(case, "error", error=bad[0]))
            else:
                then.append(case)
        for res in pool.imap(fn, then):
            take(res, then[res.index])


def estimate_s(config: SweepConfig, todo: list[dict], workers: int, out: Path, say=None) -> tuple[float, str]:
    """Seconds the cases ``todo`` will take on ``workers``, and how that was estimated:
    from the finished rows in ``out`` if there are some, else by running one case here
    (a calibration case; its result is not kept)."""
    walls = sorted(r["wall_s"] for r in finished_rows(out) if r.get("status") == "ok" and r.get("wall_s"))
    if walls:
        per_case, how = walls[len(walls) // 2], f"median of {len(walls)} finished case(s)"
    else:
        per_case, how = math.nan, "no case could be calibrated"
        for case in todo[:3]:
            try:
                r = resolve(case)
                if any(not artifacts.identification_path(*k, out / "identifications").exists() for k in r.bundles):
                    continue
                if say:
                    say(f"calibrating: one case ({case_label(case)}) to estimate the time")
                parallel.prepare_worker()
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    run_case(case, str(out / "identifications"))
                per_case, how = time.perf_counter() - t0, "one calibration case"
                break
            except (ValueError, TypeError, FileNotFoundError):
                continue
    return per_case * len(todo) / max(workers, 1), how
