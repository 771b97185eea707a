"""The comparison's report: paired ratios with bootstrap intervals, summary.md, figures.

Everything here is computed from the result rows (one per scenario, trial, checker
and mission; for a closed-loop scenario one per scenario, trial and checker, ``kind``
``closed_loop``), so anyone can recompute it from ``results.json`` (the closed-loop
figures also read the path and run files).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from highfive.util import atomic_write_text

METRICS = ("wall_time_s", "time_to_first_solution_s", "classical_checks", "rejected_samples",
           "path_cost")
# ratio-only metrics, derived from the rows: planning_s is the wall time without the final
# exact verification of the path (the same work for every checker)
RATIO_METRICS = ("wall_time_s", "planning_s", "classical_checks", "rejected_samples",
                 "path_cost")
DERIVED = {"planning_s": lambda r: (None if r.get("wall_time_s") is None
                                    or r.get("verification_s") is None
                                    else r["wall_time_s"] - r["verification_s"])}
BASELINE = "classical"
BOOTSTRAP_RESAMPLES = 2000
CLOSED_LOOP = "closed_loop"  # a closed-loop row's ``kind`` (highfive.experiments.runner)
# A closed-loop run's figures in summary.md: (row key, column title).
CLOSED_LOOP_COLUMNS = (("completion_time_s", "completion time s"),
                       ("replans", "replans"),
                       ("replans_failed", "failed replans"),
                       ("replan_latency_p50_s", "latency p50 s"),
                       ("replan_latency_p95_s", "latency p95 s"),
                       ("adopted_replan_latency_p95_s", "adopted p95 s"),
                       ("stops", "stops"),
                       ("evasions", "evasions"))
# Paired ratios checker/classical of the closed loop's run figures.
CLOSED_LOOP_RATIO_METRICS = ("completion_time_s", "replan_latency_p50_s",
                             "replan_latency_p95_s", "replans", "stops", "min_clearance_m")


def is_closed_loop(row: dict) -> bool:
    """Whether a row is a closed-loop run's (one row per run) rather than a mission's."""
    return row.get("kind") == CLOSED_LOOP


def _value(row: dict, metric: str) -> float | None:
    v = DERIVED[metric](row) if metric in DERIVED else row.get(metric)
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def paired_ratios(rows: list[dict], scenario: str, checker: str, metric: str, *,
                  baseline: str = BASELINE, min_mission: int = 0) -> dict[int, list[float]]:
    """Per trial, the ratios checker/baseline of ``metric`` over its paired missions.

    A pair is the same (scenario, trial, mission) for both checkers; it counts when
    both values are finite and the baseline's is positive (for ``path_cost``: both
    missions solved).
    """
    index = {(r["trial"], r["mission"], r["checker"]): r for r in rows
             if r["scenario"] == scenario and r["mission"] >= min_mission}
    out: dict[int, list[float]] = defaultdict(list)
    for (trial, mission, name), row in sorted(index.items()):
        if name != checker:
            continue
        base = index.get((trial, mission, baseline))
        if base is None:
            continue
        if metric == "path_cost" and not (row["solved"] and base["solved"]):
            continue
        a, b = _value(row, metric), _value(base, metric)
        if a is None or b is None or b <= 0:
            continue
        out[trial].append(a / b)
    return dict(out)


def paired_ratio(rows: list[dict], scenario: str, checker: str, metric: str, *,
                 baseline: str = BASELINE, min_mission: int = 0,
                 resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> dict:
    """Median paired ratio checker/baseline of a metric, with a 95 % bootstrap interval.

    The point estimate is the median of the per-pair ratios (pairs: see
    :func:`paired_ratios`). The interval resamples trials with replacement (all pairs
    of a drawn trial together), ``resamples`` times with a generator seeded by
    ``seed``, and takes the 2.5 and 97.5 percentiles of the resampled medians.

    Returns:
        ``{"ratio", "lo", "hi", "pairs", "trials"}``; ratio and interval are None
        when there is no pair.
    """
    by_trial = paired_ratios(rows, scenario, checker, metric, baseline=baseline,
                             min_mission=min_mission)
    trials = sorted(by_trial)
    values = [v for t in trials for v in by_trial[t]]
    if not values:
        return {"ratio": None, "lo": None, "hi": None, "pairs": 0, "trials": 0}
    ratio = float(np.median(values))
    rng = np.random.default_rng(seed)
    groups = [np.asarray(by_trial[t]) for t in trials]
    medians = np.empty(resamples)
    for i in range(resamples):
        draw = rng.integers(0, len(groups), len(groups))
        medians[i] = np.median(np.concatenate([groups[j] for j in draw]))
    lo, hi = np.percentile(medians, [2.5, 97.5])
    return {"ratio": ratio, "lo": float(lo), "hi": float(hi), "pairs": len(values),
            "trials": len(trials)}


def _median_iqr(values) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return "n/a"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{_fmt(q2)} [{_fmt(q1)}, {_fmt(q3)}]"


def _fmt(x: float) -> str:
    if abs(x) >= 1000:
        return f"{x:.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    return f"{x:.3g}"


def _ordered(names, order) -> list[str]:
    return sorted(set(names), key=lambda n: (order.index(n) if n in order else len(order), n))


CHECKER_ORDER = ["classical", "seed", "cached", "cached-free", "ompl-rrtstar"]
OMPL_ROW = "ompl-rrtstar"


def summary_markdown(rows: list[dict], meta: dict) -> str:
    """summary.md: per scenario and checker, success, medians [IQR], paired ratios."""
    planning = [r for r in rows if not is_closed_loop(r)]
    lines = ["# Checker comparison", ""]
    lines += [f"- command: `{meta.get('command', '')}`",
              f"- started: {meta.get('started', '')}, git {meta.get('git_commit', '')}",
              f"- host: {meta.get('host', '')}, CPU: {meta.get('cpu', '')}",
              f"- seed: {meta.get('seed', '')}, peak RSS per worker: "
              f"{meta.get('peak_rss_mb_max', 0):.0f} MiB"]
    if planning or not rows:
        lines += [f"- audited collisions (exact re-check at fine resolution): "
                  f"{sum(1 for r in planning if r['audited_collision'])} of "
                  f"{sum(1 for r in planning if r['solved'])} solved missions"]
    lines += ["",
              "Medians with interquartile range over trials and missions; ratios are the "
              "median of paired ratios checker/classical (same scene, start, goals, planner "
              "seed) with a 95 % bootstrap interval over trials "
              f"({BOOTSTRAP_RESAMPLES} resamples). Timings are noisy: compare ratios within "
              "one run, not absolute times across runs.", ""]
    if any(r["checker"] == OMPL_ROW for r in rows):
        lines += ["`ompl-rrtstar` is the reference peer: OMPL's RRTstar with our exact "
                  "ClassicalChecker as its validity checker, the first IK goal configuration "
                  "of each mission (same rng as ours), stopped at its first solution. OMPL is "
                  "not seedable from Python (meta `ompl_seeded`: "
                  f"{str(meta.get('ompl_seeded', False)).lower()}), so its runs are not "
                  "reproducible. It runs the missions in its own chain (each from its own "
                  "previous end), so after the first mission its start differs from ours and "
                  "its paired ratios there compare the same missions, not identical "
                  "problems; its classical checks are OMPL's validity calls and its "
                  "rejected samples are not reported. OMPL checks edges at our planner's "
                  "edge step only, without the exact fine verifier our planner applies to "
                  "every solution, so its paths can fail the audit (counted above as "
                  "audited collisions).", ""]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    for scenario in scenarios:
        srows = [r for r in rows if r["scenario"] == scenario]
        if any(is_closed_loop(r) for r in srows):
            lines += closed_loop_markdown(srows, scenario)
            continue
        checkers = _ordered((r["checker"] for r in srows), CHECKER_ORDER)
        trials = len({r["trial"] for r in srows})
        lines += [f"## {scenario} ({trials} trials)", "",
                  "| checker | success | wall time s | first solution s | classical checks "
                  "| rejected samples | path cost | audited collisions |",
                  "|---|---|---|---|---|---|---|---|"]
        for c in checkers:
            crows = [r for r in srows if r["checker"] == c]
            solved = sum(1 for r in crows if r["solved"])
            cols = [_median_iqr([_value(r, m) for r in crows]) for m in METRICS]
            lines.append(f"| {c} | {solved}/{len(crows)} ({100 * solved / len(crows):.0f} %) | "
                         + " | ".join(cols)
                         + f" | {sum(1 for r in crows if r['audited_collision'])} |")
        lines.append("")
        others = [c for c in checkers if c != BASELINE]
        if BASELINE in checkers and others:
            lines += _ratio_table(srows, scenario, others, 0,
                                  "Paired ratio checker/classical (95 % CI)")
            if len({r["mission"] for r in srows}) > 1:
                lines += _ratio_table(srows, scenario, others, 1,
                                      "Paired ratio after the first mission (95 % CI)")
        if len({r["mission"] for r in srows}) > 1:
            lines += _trend_table(srows, checkers)
    return "\n".join(lines) + "\n"


def closed_loop_markdown(rows: list[dict], scenario: str) -> list[str]:
    """summary.md's section of a closed-loop scenario: the runs' figures, paired ratios."""
    checkers = _ordered((r["checker"] for r in rows), CHECKER_ORDER)
    trials = len({r["trial"] for r in rows})
    clocks = ", ".join(sorted({str(r.get("clock")) for r in rows}))
    lines = [f"## {scenario} (closed loop, {trials} trials, {clocks} clock)", "",
             "One closed-loop run per trial and checker (`python -m highfive.simulate`: "
             "replans take their latency in scene time, the executed motion re-checked "
             "exactly against the true obstacle motion). Medians [IQR] over trials; "
             "missions met and collisions summed; min clearance: the smallest of the "
             "trials (reported up to 0.25 m). Runs ok: every mission met without a "
             "robot-at-fault collision.", "",
             "| checker | runs ok | missions met | "
             + " | ".join(title for _, title in CLOSED_LOOP_COLUMNS)
             + " | min clearance m | robot at fault / struck while stopped |",
             "|---|---|---|" + "---|" * len(CLOSED_LOOP_COLUMNS) + "---|---|"]
    for c in checkers:
        crows = [r for r in rows if r["checker"] == c]
        ok = sum(1 for r in crows if r["solved"])
        met = sum(int(r.get("missions_met") or 0) for r in crows)
        total = sum(int(r.get("missions") or 0) for r in crows)
        cols = [_median_iqr([_value(r, key) for r in crows]) for key, _ in CLOSED_LOOP_COLUMNS]
        clearances = [v for r in crows if (v := _value(r, "min_clearance_m")) is not None]
        clearance = f"{min(clearances):.4f}" if clearances else "n/a"
        fault = sum(int(r.get("robot_at_fault") or 0) for r in crows)
        struck = sum(int(r.get("struck_while_stopped") or 0) for r in crows)
        lines.append(f"| {c} | {ok}/{len(crows)} | {met}/{total} | " + " | ".join(cols)
                     + f" | {clearance} | {fault} / {struck} |")
    lines.append("")
    others = [c for c in checkers if c != BASELINE]
    if BASELINE in checkers and others:
        lines += _ratio_table(rows, scenario, others, 0,
                              "Paired ratio checker/classical of the run figures (95 % CI; "
                              "a pair needs both values, and a positive classical one: a run "
                              "that misses a mission has no completion time)",
                              metrics=CLOSED_LOOP_RATIO_METRICS)
    return lines


def _ratio_table(rows, scenario, checkers, min_mission, title,
                 metrics=RATIO_METRICS) -> list[str]:
    lines = [f"{title}:", "", "| checker | " + " | ".join(metrics) + " |",
             "|---|" + "---|" * len(metrics)]
    for c in checkers:
        cells = []
        for m in metrics:
            r = paired_ratio(rows, scenario, c, m, min_mission=min_mission)
            cells.append("n/a" if r["ratio"] is None else
                         f"{r['ratio']:.3f} [{r['lo']:.3f}, {r['hi']:.3f}] (n={r['pairs']})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return lines + [""]


def _trend_table(rows, checkers) -> list[str]:
    missions = sorted({r["mission"] for r in rows})
    lines = ["Trend over successive missions (median wall time s / classical checks / "
             "success):", "", "| checker | " + " | ".join(f"mission {i}" for i in missions)
             + " |", "|---|" + "---|" * len(missions)]
    for c in checkers:
        cells = []
        for i in missions:
            mrows = [r for r in rows if r["checker"] == c and r["mission"] == i]
            wt = [v for r in mrows if (v := _value(r, "wall_time_s")) is not None]
            ck = [v for r in mrows if (v := _value(r, "classical_checks")) is not None]
            ok = sum(1 for r in mrows if r["solved"])
            cells.append(f"{_fmt(float(np.median(wt))) if wt else 'n/a'} / "
                         f"{_fmt(float(np.median(ck))) if ck else 'n/a'} / {ok}/{len(mrows)}")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return lines + [""]


LOG_PROPERTIES = (("time", "REAL", "wall_time_s"), ("solved", "BOOLEAN", "solved"),
                  ("graph states", "INTEGER", "iterations"),
                  ("solution length", "REAL", "path_cost"),
                  ("classical checks", "INTEGER", "classical_checks"))


def log_planner_name(checker: str) -> str:
    """Planner name in results.log: OMPL's RRTstar is ``geometric_RRTstar``."""
    if checker == OMPL_ROW:
        return "geometric_RRTstar"
    return "geometric_RRTstar_" + checker.replace("-", "_")


def _log_value(row: dict, key: str, kind: str) -> str:
    v = row.get(key)
    if kind == "BOOLEAN":
        return "1" if v else "0"
    if v is None:
        return ""  # ompl_benchmark_statistics.py reads an empty field as NULL
    if kind == "INTEGER":
        return str(int(v))
    v = float(v)
    return repr(v) if math.isfinite(v) else "inf"


def benchmark_log(rows: list[dict], meta: dict, scenario: str) -> str:
    """One experiment (a scenario) in OMPL's benchmark log format.

    The format ompl_benchmark_statistics.py (and so Planner Arena) reads: a header,
    then per planner its name, common properties, run property names with types, the
    runs (values separated by ``"; "``, each line ending in ``"; "``) and a ``.``.
    A run is one (trial, mission) row.
    """
    srows = [r for r in rows if r["scenario"] == scenario]
    checkers = _ordered((r["checker"] for r in srows), CHECKER_ORDER)
    runs = {c: [r for r in srows if r["checker"] == c] for c in checkers}
    counts = {len(v) for v in runs.values()}
    total = sum(_value(r, "wall_time_s") or 0.0 for r in srows)
    lines = [f"highfive version {meta.get('git_commit') or 'unknown'}",
             f"Experiment {scenario}",
             f"Running on {meta.get('host', 'unknown')}",
             f"Starting at {meta.get('started', '')}",
             "<<<|", f"{meta.get('command', '')}", "|>>>",
             "<<<|", f"{meta.get('cpu', '')}", "|>>>",
             f"{int(meta.get('seed', 0))} is the random seed",
             f"{float(meta.get('time_limit_s', 0.0))!r} seconds per run",
             "0.0 MB per run"]
    if len(counts) == 1:
        lines.append(f"{counts.pop()} runs per planner")
    lines += [f"{total!r} seconds spent to collect the data", "0 enum types",
              f"{len(checkers)} planners"]
    for c in checkers:
        lines += [log_planner_name(c), "0 common properties",
                  f"{len(LOG_PROPERTIES)} properties for each run"]
        lines += [f"{name} {kind}" for name, kind, _ in LOG_PROPERTIES]
        lines.append(f"{len(runs[c])} runs")
        for r in sorted(runs[c], key=lambda r: (r["trial"], r["mission"])):
            lines.append("".join(_log_value(r, key, kind) + "; "
                                 for _, kind, key in LOG_PROPERTIES))
        lines.append(".")
    return "\n".join(lines) + "\n"


def write_benchmark_logs(out_dir: str | Path, rows: list[dict], meta: dict) -> list[Path]:
    """results.log (every scenario's experiment, in order) and results-SCENARIO.log.

    ompl_benchmark_statistics.py reads one experiment per file, so each scenario also
    gets its own file for Planner Arena; results.log is their concatenation.
    """
    out = Path(out_dir)
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    texts = {s: benchmark_log(rows, meta, s) for s in scenarios}
    written = []
    for s, text in texts.items():
        atomic_write_text(out / f"results-{s}.log", text)
        written.append(out / f"results-{s}.log")
    atomic_write_text(out / "results.log", "".join(texts.values()))
    return [out / "results.log", *written]


def write_summary(out_dir: str | Path, rows: list[dict], meta: dict) -> str:
    text = summary_markdown(rows, meta)
    atomic_write_text(Path(out_dir) / "summary.md", text)
    return text


def write_figures(out_dir: str | Path, rows: list[dict]) -> list[Path]:
    """Box plots per metric and checker, mission trends, best cost over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig, name):
        path = out / name
        tmp = out / f".{name}.tmp.png"
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        plt.close(fig)
        tmp.replace(path)
        written.append(path)

    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        srows = [r for r in rows if r["scenario"] == scenario]
        checkers = _ordered((r["checker"] for r in srows), CHECKER_ORDER)
        if any(is_closed_loop(r) for r in srows):
            for c in checkers:
                fig = _closed_loop_figure(Path(out_dir), [r for r in srows if r["checker"] == c],
                                          scenario, c, plt)
                save(fig, f"closed_loop_{scenario}_{c}.png")
            continue
        fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6))
        for ax, metric in zip(axes, METRICS, strict=True):
            data = [[v for r in srows if r["checker"] == c and (v := _value(r, metric)) is not None]
                    for c in checkers]
            ax.boxplot([d if d else [np.nan] for d in data])
            ax.set_xticks(range(1, len(checkers) + 1), checkers, rotation=30)
            ax.set_title(metric)
        fig.suptitle(f"{scenario}: per mission and trial")
        save(fig, f"box_{scenario}.png")
        missions = sorted({r["mission"] for r in srows})
        if len(missions) > 1:
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
            for ax, metric in zip(axes, ("wall_time_s", "rejected_samples"), strict=True):
                for c in checkers:
                    med = []
                    for i in missions:
                        vals = [v for r in srows if r["checker"] == c and r["mission"] == i
                                and (v := _value(r, metric)) is not None]
                        med.append(np.median(vals) if vals else np.nan)
                    ax.plot(missions, med, marker="o", label=c)
                ax.set_xlabel("mission")
                ax.set_title(f"median {metric}")
                ax.set_xticks(missions)
            axes[0].legend()
            fig.suptitle(f"{scenario}: trend over successive missions")
            save(fig, f"missions_{scenario}.png")
        path = _best_cost_figure(Path(out_dir), srows, checkers, scenario, plt)
        if path is not None:
            save(path, f"best_cost_{scenario}.png")
    return written


def _closed_loop_figure(out_dir: Path, rows, scenario, checker, plt):
    """One checker's closed-loop runs: replan latencies over time, clearance over time.

    Left: every replan at its start time with its latency (filled: adopted; open: any
    other outcome), one colour per trial. Right: the exact re-check's clearance of the
    executed motion over time (minimum per bin, from the path file), one line per trial,
    with each mission's time met marked.
    """
    fig, (ax_lat, ax_clr) = plt.subplots(1, 2, figsize=(11, 3.8))
    for k, row in enumerate(sorted(rows, key=lambda r: r["trial"])):
        colour = f"C{k % 10}"
        label = f"trial {row['trial']}"
        try:
            run = json.loads((out_dir / row["run_file"]).read_text())
            path = json.loads((out_dir / row["path_file"]).read_text())
        except (OSError, ValueError, KeyError):
            continue
        replans = run.get("replans", [])
        adopted = [(r["t_start"], r["latency_s"]) for r in replans if r["outcome"] == "adopted"]
        other = [(r["t_start"], r["latency_s"]) for r in replans if r["outcome"] != "adopted"]
        if adopted:
            ax_lat.scatter(*zip(*adopted, strict=True), s=16, color=colour, label=label)
        if other:
            ax_lat.scatter(*zip(*other, strict=True), s=16, facecolors="none",
                           edgecolors=colour, label=None if adopted else label)
        series = path.get("clearance_over_time") or {}
        times, clearance = series.get("times", []), series.get("min_clearance_m", [])
        if times:
            ax_clr.step(times, clearance, where="post", color=colour, lw=0.9, label=label)
        for m in run.get("missions", []):
            if m.get("met"):
                ax_clr.axvline(m["t_met"], color=colour, ls=":", lw=0.8)
    ax_lat.set_xlabel("replan start, scene time s")
    ax_lat.set_ylabel("latency s")
    ax_lat.set_title("replan latency (filled: adopted)")
    ax_clr.axhline(0.0, color="k", lw=0.6)
    ax_clr.set_xlabel("scene time s")
    ax_clr.set_ylabel("clearance m")
    ax_clr.set_title("clearance of the executed motion (dotted: mission met)")
    for ax in (ax_lat, ax_clr):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    clocks = ", ".join(sorted({str(r.get("clock")) for r in rows}))
    fig.suptitle(f"{scenario}, {checker}: closed loop ({clocks} clock)")
    return fig


def _best_cost_figure(out_dir: Path, rows, checkers, scenario, plt):
    """Best cost over time of the first mission, one line per trial and checker."""
    histories = {}
    for row in rows:
        if row["mission"] != 0 or row["checker"] in histories.get(row["trial"], {}):
            continue
        try:
            data = json.loads((out_dir / row["path_file"]).read_text())
            history = data.get("best_cost_history") or []
            points = history[0] if history else []
        except (OSError, ValueError):
            continue
        if points:
            histories.setdefault(row["trial"], {})[row["checker"]] = points
    if not histories:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.6))
    colours = {c: f"C{i}" for i, c in enumerate(checkers)}
    for trial, per in sorted(histories.items()):
        for c, points in per.items():
            pts = np.asarray(points, dtype=float)
            ax.step(pts[:, 0], pts[:, 2], where="post", color=colours.get(c, "k"), alpha=0.7,
                    label=c if trial == min(histories) else None)
    ax.set_xlabel("time s")
    ax.set_ylabel("best cost")
    ax.set_title(f"{scenario}: best cost over time (mission 0)")
    ax.legend()
    return fig
