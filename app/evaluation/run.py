"""The offline evaluation of section 5.1: LOPO hyperparameters, replays, tables, tests.

Work is split into independent jobs (the LOPO choices of one task and variant, the replays of one
participant and task) and run with joblib over `n_jobs` processes, or on a Dask cluster inside
`parallel.cluster(address)` (``--dask-scheduler``). Inside a job, identical GP fits and PIE
updates are computed once (`app.learning.sharing`), so results equal separate runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from joblib import Parallel, delayed, effective_n_jobs
from joblib.externals.loky import reusable_executor
from tqdm import tqdm

from app.evaluation import live, lopo, within
from app.evaluation.curves import Curve, replay
from app.evaluation.methods import NAMES
from app.evaluation.parallel import in_cluster
from app.evaluation.stats import mean_se, mixedlm_vs_reference
from app.evaluation.traces import Trace, by_task, earliest_completion_step, only_modality
from app.learning import metrics, sharing
from app.learning.learner import LearnerConfig

DEFAULT_METHODS = ("fixed", "implied", "no_prior", "implied_knn", "human")
VARIANTS = ("both", "explicit", "implicit")  # Table 1, Table 2, Table 3
TAUS = (0.25, 0.5, 0.75)  # Table 4
REFERENCE = "implied"
TABLE_METRICS = (*metrics.F1_NAMES, "l2", "conflict")  # every F1 reading, then Table 1's


@dataclass
class Evaluation:
    """Everything the report shows; `to_dict` is the JSON report."""

    methods: tuple[str, ...]
    eval_steps: dict[str, int]
    curves: list[Curve] = field(default_factory=list)
    selections: list[lopo.Selection] = field(default_factory=list)
    inconsistency: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    tau: dict = field(default_factory=dict)
    base_config: dict = field(default_factory=dict)
    cohort: dict = field(default_factory=dict)  # N per task, who was left out and why
    skipped: dict[str, str] = field(default_factory=dict)  # method -> why it was not run
    notes: list[str] = field(default_factory=list)  # what else a reader must know
    live: dict = field(default_factory=dict)  # section 3 on the stored beliefs (`live`)
    live_curves: list[dict] = field(default_factory=list)  # per trace, `live.trace_curves`
    within: dict = field(default_factory=dict)  # section 5.2 within subjects (`within`)
    provenance: dict = field(default_factory=dict)  # code, data snapshot, command (provenance)

    def curves_for(self, task: str, variant: str, method: str) -> list[Curve]:
        """The replays of one table cell, participants in order."""
        return [
            c for c in self.curves
            if c.task == task and c.variant == variant and c.method == method
        ]

    def to_dict(self) -> dict:
        """JSON-able report."""
        return {
            "methods": list(self.methods),
            "eval_steps": self.eval_steps,
            "base_config": self.base_config,
            "cohort": self.cohort,
            "provenance": self.provenance,
            "tables": self.tables,
            "tau": self.tau,
            "inconsistency": self.inconsistency,
            "live": self.live,
            "within": self.within,
            "skipped": self.skipped,
            "notes": self.notes,
            "selections": [s.to_dict() for s in self.selections],
            "most_selected": most_selected(self.selections),
            "curves": [c.to_dict() for c in self.curves],
        }


def most_selected(selections: list[lopo.Selection]) -> dict[str, dict]:
    """Per task/variant/method, how often each setting was chosen across folds (appendix)."""
    out: dict[str, dict] = {}
    for s in selections:
        key = f"{s.task}/{s.variant}/{s.method}"
        label = ", ".join(f"{k}={v:g}" for k, v in sorted(s.chosen.items()))
        out.setdefault(key, {})
        out[key][label] = out[key].get(label, 0) + 1
    return {k: dict(sorted(v.items(), key=lambda kv: -kv[1])) for k, v in out.items()}


def _variant(traces: list[Trace], variant: str) -> list[Trace]:
    return traces if variant == "both" else [only_modality(t, variant) for t in traces]


def _run(jobs: list, n_jobs: int, desc: str, progress: bool) -> list:
    """Run delayed jobs in parallel with a tqdm bar, results in job order."""
    if not jobs:
        return []
    n_jobs = -1 if in_cluster() else n_jobs  # on a Dask cluster: every worker
    results = Parallel(n_jobs=n_jobs, return_as="generator")(jobs)
    return list(tqdm(results, total=len(jobs), desc=desc, disable=not progress, leave=False))


def _config(base: LearnerConfig, variant: str, method: str, **overrides) -> LearnerConfig:
    use = {"both": (True, True), "explicit": (True, False), "implicit": (False, True)}[variant]
    return replace(
        base, implication=method, use_explicit=use[0], use_implicit=use[1], **overrides
    )


def evaluate(
    traces: list[Trace],
    methods: tuple[str, ...] = DEFAULT_METHODS,
    base: LearnerConfig | None = None,
    variants: tuple[str, ...] = VARIANTS,
    taus: tuple[float, ...] = TAUS,
    n_jobs: int = 1,
    seed: int = 0,
    progress: bool = True,
    llm=None,
    horizon: str = "full",
    skipped: dict[str, str] | None = None,
    release_workers: bool = False,
) -> Evaluation:
    """Run the whole offline evaluation on `traces` (one per participant and task).

    `horizon` "full" replays every recorded step (curves to the end); "eval" stops at the
    earliest completion step, where every table is read (same tables, shorter curves).
    `skipped` gives the reason of a method left out (default: not requested).
    `release_workers` stops joblib's worker processes after the parallel work (the CLI: the
    report phase then runs without their memory); leave it off where other code shares them.
    """
    if horizon not in ("full", "eval"):
        raise ValueError(f"horizon must be 'full' or 'eval', got {horizon!r}")
    base = base or LearnerConfig()
    tasks = by_task(traces)
    eval_steps = {task: earliest_completion_step(ts) for task, ts in tasks.items()}
    result = Evaluation(tuple(methods), eval_steps, base_config=base.to_dict())
    result.skipped = {m: (skipped or {}).get(m, "not requested (--methods)")
                      for m in NAMES if m not in methods}

    # 1. LOPO choices (held-out participant never used for its own fold); one job per task and
    #    chunk of held-out participants, so every variant and tuned method of a fold shares its
    #    D, queries and GP fits (IMPLIED and No-Prior fit the same GP per fold and θ).
    #    Variants keep the whole traces: the config's use_explicit / use_implicit restrict what
    #    is learned from and scored, while P_learned trains on all direct evidence (Eq. 3).
    sel_keys, sel_jobs = [], []
    for task, ts in tasks.items():
        tuned = [m for m in methods if m in lopo.TUNED and len(ts) >= 3]
        result.notes += [f"{task}/{variant}/{m}: hyperparameters not chosen by LOPO (fewer "
                         "than 3 participants); the base settings were used"
                         for variant in variants for m in methods
                         if m in lopo.TUNED and len(ts) < 3]
        cells = [(variant, m) for variant in variants for m in tuned]
        if not cells:
            continue
        configs = [_config(base, variant, m) for variant, m in cells]
        people = [t.participant for t in ts]
        chunks = min(len(people), 2 * effective_n_jobs(n_jobs))  # contiguous, near-equal
        for chunk in np.array_split(np.array(people, dtype=object), chunks):
            sel_keys.append((task, cells))
            sel_jobs.append(delayed(_select_folds)(list(chunk), ts, configs, seed))
    picked: dict[tuple[str, str, str], list[lopo.Selection]] = {}
    for (task, cells), batches in zip(
            sel_keys, _run(sel_jobs, n_jobs, "LOPO selection", progress), strict=True):
        for (variant, method), batch in zip(cells, batches, strict=True):
            picked.setdefault((task, variant, method), []).extend(
                replace(s, variant=variant) for s in batch)
    chosen = {}
    for (task, variant, method), batch in picked.items():  # task, variant, method order
        result.selections += batch
        chosen.update({(task, variant, method, s.held_out): s.chosen for s in batch})

    # 2. Replays: every method × variant × participant, plus τ sensitivity for IMPLIED; one job
    #    per participant and task, so its replays share GP fits and identical PIE updates.
    last = {task: (None if horizon == "full" else step) for task, step in eval_steps.items()}
    rep_jobs, sizes = [], []
    for task, ts in tasks.items():
        for t in ts:
            runs = []
            for variant in variants:
                for method in methods:
                    over = chosen.get((task, variant, method, t.participant), {})
                    runs.append((_config(base, variant, method, **over), variant))
            if "implied" in methods and "both" in variants:
                for tau in taus:
                    if np.isclose(tau, base.tau):
                        continue
                    over = chosen.get((task, "both", "implied", t.participant), {})
                    runs.append((_config(base, "both", "implied", tau=tau, **over),
                                 f"tau={tau:g}"))
            rep_jobs.append(delayed(_replay_all)(t, runs, last[task], eval_steps[task], llm))
            sizes.append(len(runs) * len(t.history) ** 2)  # each replayed step refits its prefix
    # longest first, so the last jobs to start are short and the workers finish together
    order = sorted(range(len(rep_jobs)), key=lambda i: -sizes[i])
    done = _run([rep_jobs[i] for i in order], n_jobs, "replays", progress)
    by_job = dict(zip(order, done, strict=True))
    result.curves = [c for i in range(len(rep_jobs)) for c in by_job[i]]

    # 3. Section 3 on the stored live beliefs, the last parallel work; then the workers go
    live_steps = live.eval_steps(traces)
    live_jobs = [delayed(live.trace_curves)(t, live_steps[t.task], base.gamma)
                 for t in traces if live.has_live(t)]
    if live_jobs:
        result.live_curves = _run(live_jobs, n_jobs, "live beliefs", progress)
    if release_workers:
        _release_workers()

    result.tables = {v: _table(result, v) for v in variants}
    if "implied" in methods and "both" in variants:
        result.tau = _tau_table(result, taus, base.tau)
    result.inconsistency = {task: inconsistency(ts, base) for task, ts in tasks.items()}
    if live_jobs:
        result.live = live.summarise(result.live_curves)
        result.within = within.summarise(traces, result.live_curves, base.gamma)
    return result


def _release_workers() -> None:
    """Stop joblib's idle worker processes once the parallel work is done (issue 12).

    The tables, mixed models and report that follow run here alone; idle workers would keep
    their memory (numba, caches: ~330 MB each) until loky's idle timeout.
    """
    if in_cluster():
        return

    executor = reusable_executor._executor
    if executor is not None:
        executor.shutdown(wait=True)


def _select_folds(held_outs: list[str], traces: list[Trace], configs: list[LearnerConfig],
                  seed: int) -> list[list[lopo.Selection]]:
    """`lopo.select_folds` with identical GP fits of the per-collaborator scope shared."""
    with sharing.shared():
        return lopo.select_folds(held_outs, traces, configs, seed)


def _replay_all(trace: Trace, runs: list[tuple[LearnerConfig, str]], max_step: int | None,
                eval_step: int, llm) -> list[Curve]:  # noqa: ANN001
    """Every (config, variant label) replay of one trace; identical GP and PIE work done once."""
    with sharing.shared():
        return [replay(trace, cfg, label, max_step=max_step, eval_step=eval_step, llm=llm)
                for cfg, label in runs]


def _at(curve: Curve, step: int, metric: str) -> float:
    if metric == "conflict":
        return curve.conflict
    values = getattr(curve, metric)  # f1, f1_macro, f1_weighted, accuracy or l2
    return float(values[step]) if step < len(values) else float("nan")


def _cell(curves: list[Curve], step: int) -> dict:
    out = {}
    for metric in TABLE_METRICS:
        m, se = mean_se([_at(c, step, metric) for c in curves])
        out[metric] = {"mean": m, "se": se}
    return out


def _values(curves: list[Curve], step: int, metric: str) -> dict[str, float]:
    return {c.participant: _at(c, step, metric) for c in curves}


def _table(result: Evaluation, variant: str, methods=None, label=None) -> dict:
    """Table 1/2/3 layout: per task, per method, mean ± SE and MixedLM p vs IMPLIED."""
    table = {}
    for task, step in result.eval_steps.items():
        rows = {}
        per_metric: dict[str, dict[str, dict[str, float]]] = {m: {} for m in TABLE_METRICS}
        for method in methods or result.methods:
            curves = result.curves_for(task, label or variant, method)
            if not curves:
                continue
            rows[method] = _cell(curves, step)
            if method.startswith("llm"):  # actions the fixed rule labelled instead of the LLM
                rows[method]["llm_fallbacks"] = sum(len(c.fallbacks) for c in curves)
            for metric in per_metric:
                if metric in metrics.F1_NAMES and method == "human":
                    continue  # human labels are the ground truth of F1
                per_metric[metric][method] = _values(curves, step, metric)
        tests = {
            metric: mixedlm_vs_reference(vals, REFERENCE)
            for metric, vals in per_metric.items()
            if REFERENCE in vals
        }
        participants = sorted({c.participant for m in rows
                               for c in result.curves_for(task, label or variant, m)})
        table[task] = {"step": step, "rows": rows, "tests": tests, "n": len(participants),
                       "participants": participants}
    return table


def _tau_table(result: Evaluation, taus, default_tau: float) -> dict:
    """Table 4: IMPLIED at each τ; τ = default reuses the main replay; tests vs default τ."""
    out = {}
    for task, step in result.eval_steps.items():
        rows, per_metric = {}, {m: {} for m in TABLE_METRICS}
        for tau in taus:
            name = f"{tau:g}"
            variant = "both" if np.isclose(tau, default_tau) else f"tau={tau:g}"
            curves = result.curves_for(task, variant, "implied")
            rows[name] = _cell(curves, step)
            for metric in per_metric:
                per_metric[metric][name] = _values(curves, step, metric)
        ref = f"{default_tau:g}"
        tests = {m: mixedlm_vs_reference(v, ref) for m, v in per_metric.items()}
        n = len({p for v in per_metric["l2"].values() for p in v})
        out[task] = {"step": step, "rows": rows, "tests": tests, "n": n}
    return out


def inconsistency(traces: list[Trace], base: LearnerConfig) -> dict:
    """Section 3: fixed rule vs participant labels, per participant then mean ± SE, per modality."""
    out = {}
    for modality in ("both", "explicit", "implicit"):
        ts_rates, label_rates = [], []
        for t in _variant(traces, modality):
            ts_rates.append(metrics.timestep_inconsistency(list(t.history)))
            label_rates.append(metrics.label_inconsistency(list(t.history)))
        tm, tse = mean_se(ts_rates)
        lm, lse = mean_se(label_rates)
        out[modality] = {
            "timestep": {"mean": tm, "se": tse},
            "label": {"mean": lm, "se": lse},
            "participants": int(np.sum(np.isfinite(np.asarray(ts_rates, float)))),
        }
    return out
