"""``implied evaluate --study ID | --export DIR --methods ... --out report/``: section 5.1."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app.admin import audit
from app.commands.simulate import llm_client as _llm
from app.commands.simulate import method_list
from app.config import Settings
from app.domains.fingerprint import warnings_for
from app.evaluation import sources
from app.evaluation.flow import flow
from app.evaluation.methods import NAMES
from app.evaluation.provenance import provenance
from app.evaluation.versions import pooling_error, public, summary

HELP = "offline evaluation of implication models on recorded sessions (LOPO, tables, plots)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Source (--study or --export), --methods, --out, variants, jobs."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--study", help="study id in the database")
    source.add_argument("--export", type=Path, help="an export directory (implied export)")
    parser.add_argument("--methods", type=method_list,
                        default=("fixed", "implied", "no_prior", "implied_knn", "human"))
    parser.add_argument("--out", type=Path, default=Path("report"))
    parser.add_argument("--variants", default="both,explicit,implicit",
                        help="both (Table 1), explicit (Table 2), implicit (Table 3)")
    parser.add_argument("--taus", default="0.25,0.5,0.75", help="τ values of Table 4")
    parser.add_argument("--n-jobs", type=int, default=-1, help="joblib workers (-1: all cores)")
    parser.add_argument("--dask-scheduler", metavar="tcp://HOST:PORT",
                        help="run LOPO folds and replays on this Dask distributed scheduler "
                             "(default: $IMPLIED_DASK_SCHEDULER; needs the [cluster] extra)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the LOPO splits")
    parser.add_argument("--include-excluded", action="store_true")
    parser.add_argument("--include-incomplete", action="store_true",
                        help="also evaluate sessions not completed (default: completed only)")
    parser.add_argument("--study-version", type=int, metavar="ID",
                        help="evaluate only the sessions of this study version (study_version_id)")
    parser.add_argument("--pool-versions", action="store_true",
                        help="pool sessions of study versions whose analysed settings differ "
                             "(default: refuse; the report lists every version and its hashes)")
    parser.add_argument("--url", help="SQLAlchemy URL for --study")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--horizon", choices=("full", "eval"), default="full",
                        help="replay every step (full curves) or stop at the evaluation step")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a learner setting (default: the study's own settings)")
    parser.add_argument("--targets-out", type=Path, metavar="FILE",
                        help="also write the participants' behaviour statistics as a "
                             "calibration targets file (bench/calibrate.py --targets FILE)")


def _base_config(traces, overrides: list[str]):
    """The recorded sessions' learner settings (else the appendix defaults), plus --set."""
    # deferred: loads scipy
    from app.learning.learner import LearnerConfig

    recorded = next((t.live.get("config") for t in traces if t.live.get("config")), None)
    values = dict(recorded or LearnerConfig().to_dict())
    for item in overrides:
        key, _, raw = item.partition("=")
        try:
            values[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            values[key.strip()] = raw
    return LearnerConfig.from_dict(values)


def _loaded(args: argparse.Namespace):
    if args.export:
        return sources.export(args.export, args.include_excluded, args.include_incomplete)
    # deferred: loads sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker, snapshot
    from app.study.known import require_known

    engine = make_engine(args.url or Settings().database_url)
    try:
        with make_sessionmaker(engine)() as db:
            snapshot(db)  # one consistent read; never the write lock (issue 12)
            require_known(db, args.study)
            loaded = sources.database(db, args.study, args.include_excluded,
                                      args.include_incomplete)
            db.rollback()
    finally:
        engine.dispose()
    return loaded


def _warn_fingerprints(args: argparse.Namespace) -> None:
    """Say on stderr when an installed domain differs from the one the data were recorded with
    (the export manifest's fingerprints, or the episodes' in the database)."""
    if args.export:
        manifest = Path(args.export) / "manifest.json"
        recorded = json.loads(manifest.read_text()).get("domains", {}) if manifest.is_file() else {}
    else:
        # deferred: loads scipy, sqlalchemy
        from app.db.engine import make_engine, make_sessionmaker
        from app.export.study import recorded_domains

        engine = make_engine(args.url or Settings().database_url)
        try:
            with make_sessionmaker(engine)() as db:
                recorded = recorded_domains(db, args.study)
        finally:
            engine.dispose()
    for line in warnings_for(recorded):
        print(f"evaluate: warning: {line}", file=sys.stderr)


def _cohort(loaded, traces, include_incomplete: bool, include_excluded: bool) -> dict:
    """N per task, the participant flow, and every session or trace left out with why."""
    # deferred: loads scipy
    from app.evaluation.traces import by_task

    kept = {id(t) for t in traces}
    unlabelled = [{"session_id": t.live.get("session_id"), "participant": t.participant,
                   "reason": f"no participant labels of unchosen actions ({t.task})"}
                  for t in loaded.traces if id(t) not in kept]
    return {"participants": {task: len(ts) for task, ts in by_task(traces).items()},
            "include_incomplete": include_incomplete,
            "flow": flow(loaded.sessions, {t.live.get("session_id") for t in traces},
                         include_excluded, include_incomplete),
            "left_out": loaded.left_out + unlabelled}


def _versions(loaded, traces, only: int | None) -> tuple[list, list[dict], list[dict]]:
    """(traces kept, sessions left out by --study-version, the study versions of the kept)."""
    of = loaded.session_versions
    dropped: dict[int, dict] = {}
    if only is not None:
        for t in traces:
            sid = t.live.get("session_id")
            if of.get(sid) != only:
                dropped[sid] = {"session_id": sid, "participant": t.participant.split("/")[0],
                                "reason": f"study version {of.get(sid)} (--study-version {only})"}
        traces = [t for t in traces if t.live.get("session_id") not in dropped]
    kept = {t.live.get("session_id") for t in traces}
    return traces, list(dropped.values()), summary(loaded.study_versions, of, kept)


def _skipped(methods) -> dict[str, str]:  # noqa: ANN001
    """Why each LLM baseline not asked for was not run (the report names them)."""
    if Settings().llm_base_url:
        why = "not requested (--methods); an LLM endpoint is configured"
    else:
        why = ("not run: the LLM baselines need an OpenAI-compatible endpoint "
               "(IMPLIED_LLM_BASE_URL is not set; the paper used Gemini 3.0 Flash)")
    return {m: why for m in NAMES if m.startswith("llm") and m not in methods}


def run(args: argparse.Namespace) -> int:
    """Load traces, run the evaluation, write report.json / report.html / plots."""
    # deferred: loads jinja2, joblib, scipy
    from app.evaluation.report import write_report
    from app.evaluation.run import VARIANTS, evaluate

    variants = tuple(v for v in args.variants.split(",") if v)
    if any(v not in VARIANTS for v in variants):
        print(f"evaluate: variants must be among {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    try:
        loaded = _loaded(args)
        _warn_fingerprints(args)
        traces = [t for t in loaded.traces if any(o.human_labels for o in t.history)]
        llm = _llm(args.methods)
        base = _base_config(traces, args.set)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 2
    traces, dropped, pooled = _versions(loaded, traces, args.study_version)

    problem = pooling_error(pooled)
    if problem and not args.pool_versions:
        print(f"evaluate: {problem}", file=sys.stderr)
        return 2
    if len({t.participant for t in traces}) < 3:
        print("evaluate: need traces with implication labels from >= 3 participants",
              file=sys.stderr)
        return 2
    # deferred: loads joblib
    from app.evaluation.parallel import cluster, scheduler_address

    try:
        with cluster(scheduler_address(args.dask_scheduler)):
            result = evaluate(traces, args.methods, base=base, variants=variants,
                              taus=tuple(float(x) for x in args.taus.split(",") if x),
                              n_jobs=args.n_jobs, seed=args.seed, progress=not args.quiet,
                              llm=llm, horizon=args.horizon, skipped=_skipped(args.methods),
                              release_workers=True)
    except ValueError as exc:  # an unreachable or malformed scheduler address
        print(f"evaluate: {exc}", file=sys.stderr)
        return 2
    result.cohort = _cohort(loaded, traces, args.include_incomplete, args.include_excluded)
    result.provenance = _provenance(args, loaded, base)
    result.cohort["left_out"] += dropped
    result.cohort["versions"] = public(pooled)
    result.cohort["pooled_versions"] = bool(problem)  # versions with differing settings pooled
    for r in result.cohort["left_out"]:
        print(f"evaluate: left out {r['participant']} (session {r['session_id']}): {r['reason']}",
              file=sys.stderr)
    paths = write_report(result, args.out)
    if args.targets_out:
        # deferred: loads scipy
        from app.evaluation.targets import write_targets

        print(f"wrote calibration targets {write_targets(traces, args.targets_out)}")
    if args.study:
        _audit(args, traces)
    print(f"wrote {paths['html']} and {paths['json']}")
    return 0


def _provenance(args: argparse.Namespace, loaded, base) -> dict:  # noqa: ANN001
    """The report's provenance: code version, the data's source and time, the command."""
    if args.export:
        source = f"export {args.export} (written {loaded.snapshot_at or 'at an unknown time'})"
    else:
        # deferred: loads sqlalchemy
        from sqlalchemy.engine import make_url

        url = make_url(args.url or Settings().database_url).render_as_string(hide_password=True)
        source = f"database {url}, study {args.study!r} (one snapshot)"
    command = getattr(args, "_argv", None) or sys.argv[1:]
    return provenance(command, source, loaded.snapshot_at, base.to_dict(), args.seed)


def _audit(args: argparse.Namespace, traces) -> None:
    """An evaluation of a study in the database is an audited read of its records."""
    # deferred: loads sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker

    engine = make_engine(args.url or Settings().database_url)
    with make_sessionmaker(engine)() as db:
        audit.record(db, "cli", "admin", "evaluate", f"study:{args.study}",
                     methods=list(args.methods), out=str(args.out),
                     participants=len({t.participant for t in traces}),
                     include_excluded=bool(args.include_excluded))
        db.commit()
    engine.dispose()
