"""``python -m highfive.bench planner``: RRT* with a checker, and OMPL's RRTstar.

RRT* (:class:`highfive.planning.RRTStar`, stop at the first verified solution) on the
scenario's first mission for ``--seeds`` seeds with one checker; for a cached checker
the exact checker is run on the same seeds too (paired ratios). With ``--with-ompl``,
OMPL's RRTstar with our exact checker as its validity callback on the same problem
(:mod:`highfive.peers.ompl`). Every solved path is re-checked with the exact checker at
edge step :data:`~highfive.constants.FINE_RECHECK_STEP`.

``--anytime S`` adds an ``anytime`` section: per seed, our RRT* in anytime mode
(``RRTStarOptions(time_limit_s=S, anytime=True)``) and, with ``--with-ompl``, OMPL's
RRTstar for S seconds (cost threshold 0: it never stops at a solution). Reported per
planner: the best path cost at S s in OUR metric (OMPL's R^7 path measured as the
straight motion it executes; OMPL's own length for reference), the solved rate, the
fine re-check of the final paths and the median best cost at 1, 2, 5 and S s; plus the
paired per-seed ratio ours / OMPL of the best cost.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from highfive.bench.common import BadInput, median_or_none, ratio
from highfive.constants import FINE_RECHECK_STEP, STEERING_RANGE_FRACTION
from highfive.goals import NoGoalError
from highfive.peers.ompl import ompl_available, run_ompl, run_ompl_anytime
from highfive.planning import RRTStarOptions, default_steering_range, verify_path
from highfive.planning.path import path_cost

if TYPE_CHECKING:
    from highfive.problem import Problem

# Times (s) at which anytime best costs are reported (those below S, then S).
ANYTIME_CHECKPOINTS_S = (1.0, 2.0, 5.0)
# An iteration cap no anytime run reaches: the time limit ends it.
ANYTIME_MAX_ITERATIONS = 10**9
OMPL_MISSING = "ompl not installed (pip install ompl)"


def run_planner(args, problem: Problem, progress: Callable[[str], None]) -> dict:
    """The planner benchmark (see the module docstring); one JSON-ready dict.

    Args:
        args: the parsed ``planner`` command line.
        problem: the scenario's problem; every run gets a fresh checker of the registry
            on its scene model, the problem's verifier, and its exact checker for goal
            IK and OMPL's validity callback.
        progress: receives one-line progress messages.

    Raises:
        BadInput: the scenario has no missions.
    """
    scenario = problem.scenario
    if not scenario.missions:
        raise BadInput(f"{scenario.name}: the scenario has no missions")
    space = problem.space
    fine = problem.exact_checker(FINE_RECHECK_STEP)
    names = [args.checker] + (["classical"] if args.checker != "classical" else [])
    ompl_ok, ompl_msg = False, None
    if args.with_ompl:
        ompl_ok = ompl_available()
        if not ompl_ok:
            ompl_msg = OMPL_MISSING
            print(f"warning: {ompl_msg}: skipping the OMPL peer", file=sys.stderr)
    seeds = list(range(args.seed, args.seed + args.seeds))
    runs: dict[str, list[dict]] = {n: [] for n in names}
    ompl_runs: list[dict] = []
    goal_info = []
    seed_goals: list[tuple[int, Any]] = []
    for s in seeds:
        try:
            goals = problem.goals(0, np.random.default_rng(s), args.goals)
        except NoGoalError as error:
            goal_info.append({"seed": s, "error": str(error)})
            seed_goals.append((s, None))
            for n in names:
                runs[n].append({"seed": s, "solved": False, "status": "invalid_goal"})
            continue
        goal_info.append({"seed": s, "goals": len(goals)})
        seed_goals.append((s, goals))
        for name in (names if (s - args.seed) % 2 == 0 else names[::-1]):  # alternate order
            rec = _first_solution_run(args, problem, name, goals, s, fine)
            runs[name].append(rec)
            progress(f"seed {s} {name}: {rec['status']}, first solution "
                     f"{rec['time_to_first_solution_s']}, {rec['iterations']} iterations")
        if ompl_ok:
            rec = run_ompl(problem.exact, space, _start(problem), goals[0], args.time_limit,
                           _steering_range(problem), args.ompl_goal_threshold)
            rec["seed"] = s
            ompl_runs.append(rec)
            progress(f"seed {s} ompl: {rec['status']}, {rec['wall_time_s']:.3f} s")
    out: dict[str, Any] = {"command": "planner", "seeds": seeds, "time_limit_s": args.time_limit,
                           "checker": args.checker, "range": _steering_range(problem),
                           "goals": goal_info, "edge_step": space.edge_step,
                           "verifier_edge_step": problem.verifier.space.edge_step,
                           "verifier_edge_check": problem.verifier.edge_check,
                           "fine_recheck_step": FINE_RECHECK_STEP}
    out["results"] = {n: _summary(r) for n, r in runs.items()}
    out["runs"] = runs
    if args.checker != "classical":
        out["paired_vs_classical"] = {
            "time_to_first_solution_ratio": _paired(runs[args.checker], runs["classical"],
                                                    "time_to_first_solution_s"),
            "classical_checks_ratio": _paired(runs[args.checker], runs["classical"],
                                              "classical_checks"),
            **_paired_search(runs[args.checker], runs["classical"]),
        }
    if args.with_ompl:
        out["ompl"] = (_ompl_section(out, args.checker, ompl_runs) if ompl_ok
                       else {"available": False, "message": ompl_msg})
    if args.anytime is not None:
        out["anytime"] = run_anytime(args, problem, seed_goals, ompl_ok, progress, fine=fine)
    out["notes"] = _planner_notes(problem)
    return out


def _start(problem: Problem) -> np.ndarray:
    return np.asarray(problem.scenario.robot.start, dtype=float)


def _steering_range(problem: Problem) -> float:
    """OMPL RRTstar's default steering range on our space (ours derives the same)."""
    return default_steering_range(problem.space)


def _first_solution_run(args, problem: Problem, name: str, goals, seed: int, fine) -> dict:
    """One RRT* run stopped at its first verified solution, with a fresh ``name`` checker."""
    checker = problem.new_checker(name)
    planner = problem.planner(RRTStarOptions(time_limit_s=args.time_limit, anytime=False),
                              checker=checker)
    res = planner.plan(_start(problem), goals, np.random.default_rng(seed), seed=seed)
    wall = res.wall_time_s
    rec = {"seed": seed, "status": res.status.value, "solved": res.solved,
           "time_to_first_solution_s": res.time_to_first_solution_s,
           "iterations_to_first_solution": res.iterations_to_first_solution,
           "iterations": res.iterations, "wall_time_s": wall,
           "iterations_per_s": res.iterations / wall if wall > 0 else None,
           "rejected_samples": res.rejected_samples,
           "proved_rejections": res.proved_rejections, "rewires": res.rewires,
           "tree_size": res.tree_size, "parent_batch": planner.parent_batch,
           "later_batch": planner.later_batch,
           "cost": res.cost if res.solved else None,
           "classical_checks": res.checker_stats.get("classical_checks"),
           "cache_hits": res.checker_stats.get("cache_hits"),
           "time_split_share": {k: v / wall for k, v in res.time_split.items()}
           if wall > 0 else {},
           # the exact verification of the path (the verifier's time, within the run)
           "verification_s": float(res.time_split.get("verification", 0.0))}
    if res.solved:
        rec["fine_recheck_free"] = verify_path(fine, res.path, res.times)
    return rec


def _ompl_section(out: dict, checker: str, ompl_runs: list[dict]) -> dict:
    """OMPL's runs, their summary and our median time to first solution over theirs."""
    section = {"available": True, "summary": _summary(ompl_runs), "runs": ompl_runs}
    theirs = section["summary"].get("median_time_to_first_solution_s")
    ours = out["results"]["classical"].get("median_time_to_first_solution_s")
    section["classical_over_ompl_median_ttfs"] = ratio(ours, theirs)
    mine = out["results"][checker].get("median_time_to_first_solution_s")
    section[f"{checker}_over_ompl_median_ttfs"] = ratio(mine, theirs)
    return section


def _planner_notes(problem: Problem) -> list[str]:
    verifier = problem.verifier
    how = {"clearance": "most points proved free by Drake's clearance at a nearby point: "
                        "not sound, Drake's distances can overstate",
           "certified": "most points proved free by certified distance bounds at a nearby "
                        "point, the rest by Drake's collision check: the verdicts of "
                        "checking each"}.get(verifier.edge_check,
                                             "each point by Drake's collision check")
    return [
        "RRTStar stops at its first verified solution (anytime=False); its verifier is the "
        f"exact checker at edge step {verifier.space.edge_step:g} ({how}); every solved path "
        f"is re-checked point by point at edge step {FINE_RECHECK_STEP:g}",
        "paired_vs_classical splits the time to first solution at the exact verification, "
        "which every checker pays in full: search_time_ratio compares the times without it "
        "(what the checker changes), verification_floor is a checker's verification over the "
        "exact checker's whole time (the ratio it would reach if its search cost nothing); "
        "runs' verification_s",
        "our planner gets the mission's IK goal set (--goals); OMPL gets the first goal "
        "configuration with --ompl-goal-threshold",
        "our runs use uniform sampling from the same seed for every checker, so the paired "
        "runs differ only by the checker; cached checkers start cold on every seed; the order of "
        "the paired runs alternates between seeds",
        "delayed checking hands each checker its own preferred_parent_batch of candidate "
        "parents per call (runs' parent_batch; the exact checker and the obstacle-only caches "
        "2, the two-sided cache 4: what each is fastest with) and, once those all collide, "
        "its preferred_later_batch per further call (runs' later_batch; 0: all the unchecked "
        "candidates, the two-sided cache's), which changes the edges checked, not the tree "
        "of a checker with exact answers (seed's unsound regions can change its tree)",
        "the planner first asks a checker that can prove collisions without Drake (the "
        "certified caches' proved_in_collision; with moving obstacles "
        "proved_in_static_collision, a collision with a static obstacle, at every time) about "
        "each new configuration; a proved one is rejected before its edges are checked "
        "(proved_rejections per run; the same verdicts and tree as checking its edges)",
        "OMPL: RealVectorStateSpace(7) with our bounds, [-pi, pi] on the continuous joints q3 "
        "and q7 (OMPL does not wrap them: its paths may turn the long way round; they are "
        "re-checked as straight lines in R^7); validity = our exact checker's "
        "is_config_free in a Python callback; motion resolution = our edge step; range = "
        f"{STEERING_RANGE_FRACTION:g} * our space extent; cost threshold inf so it stops at its "
        "first solution; OMPL's RNG is not seeded from Python (no binding), so its runs are "
        "not reproducible",
    ]


def _summary(runs: list[dict]) -> dict:
    solved = [r for r in runs if r.get("solved")]
    ttfs = [r["time_to_first_solution_s"] for r in solved]
    out = {"runs": len(runs), "solved": len(solved),
           "solved_rate": len(solved) / len(runs) if runs else None,
           "median_time_to_first_solution_s": float(np.median(ttfs)) if ttfs else None,
           "time_to_first_solution_s_q25_q75": (np.percentile(ttfs, [25, 75]).tolist()
                                                if ttfs else None),
           "time_to_first_solution_s_min_max": [min(ttfs), max(ttfs)] if ttfs else None}
    for key in ("iterations_per_s", "classical_checks", "iterations_to_first_solution", "cost",
                "collision_share", "validity_calls"):
        vals = [r[key] for r in (solved or runs) if r.get(key) is not None]
        if vals:
            out[f"median_{key}"] = float(np.median(vals))
    shares = [r["time_split_share"] for r in solved if "time_split_share" in r]
    if shares:
        out["median_time_split_share"] = {k: float(np.median([s[k] for s in shares]))
                                          for k in shares[0]}
    out["fine_recheck"] = _fine_recheck_summary(solved)
    return out


def _fine_recheck_summary(solved: list[dict]) -> dict:
    rechecked = [r for r in solved if "fine_recheck_free" in r]
    return {"step": FINE_RECHECK_STEP, "checked": len(rechecked),
            "collision_free": sum(bool(r["fine_recheck_free"]) for r in rechecked)}


def _paired(runs_a: list[dict], runs_b: list[dict], key: str) -> dict:
    ratios = [a[key] / b[key] for a, b in zip(runs_a, runs_b, strict=True)
              if a.get("solved") and b.get("solved") and a.get(key) and b.get(key)]
    return {"pairs": len(ratios),
            "median": float(np.median(ratios)) if ratios else None,
            "min_max": [min(ratios), max(ratios)] if ratios else None}


def _paired_search(runs_a: list[dict], runs_b: list[dict]) -> dict:
    """The time to first solution split at the exact verification, which both checkers pay
    in full (the verifier is the exact checker, whatever the planner's checker):

    - ``search_time_ratio``: per seed, (time to first solution - verification) of ``a``
      over the same of ``b``: what the checker changes;
    - ``verification_floor``: per seed, ``a``'s verification over ``b``'s time to first
      solution: the ratio ``a`` would reach if its search cost nothing.
    """
    search, floor = [], []
    for a, b in zip(runs_a, runs_b, strict=True):
        if not (a.get("solved") and b.get("solved")) or "verification_s" not in a:
            continue
        ta, tb = a["time_to_first_solution_s"], b["time_to_first_solution_s"]
        sa, sb = ta - a["verification_s"], tb - b["verification_s"]
        if tb > 0:
            floor.append(a["verification_s"] / tb)
        if sb > 0:
            search.append(sa / sb)

    def summary(values):
        return {"pairs": len(values), "median": float(np.median(values)) if values else None,
                "min_max": [min(values), max(values)] if values else None}

    return {"search_time_ratio": summary(search), "verification_floor": summary(floor)}


# --- anytime --------------------------------------------------------------------------


def anytime_checkpoints(limit: float) -> list[float]:
    """The times (s) at which anytime best costs are reported: 1, 2, 5 (below S) and S."""
    return [t for t in ANYTIME_CHECKPOINTS_S if t < limit] + [float(limit)]


def history_cost_at(history, t: float) -> float:
    """Best verified cost known at time t from (time_s, iteration, cost) entries (inf if none)."""
    best = math.inf
    for time_s, _, cost in history:
        if time_s <= t:
            best = cost
    return best


def _anytime_summary(runs: list[dict], checkpoints: list[float]) -> dict:
    solved = [r for r in runs if r.get("solved")]
    costs = [r["best_cost"] for r in solved]
    out = {"runs": len(runs), "solved": len(solved),
           "solved_rate": len(solved) / len(runs) if runs else None,
           "median_best_cost": float(np.median(costs)) if costs else None,
           "best_cost_min_max": [min(costs), max(costs)] if costs else None,
           "fine_recheck": _fine_recheck_summary(solved)}
    hist = {}
    for k, t in enumerate(checkpoints):
        at = [r["history"][k]["cost"] if r.get("history") else None for r in runs]
        hist[f"{t:g}"] = {"median_best_cost": median_or_none(at),
                          "solved": sum(c is not None for c in at)}
    out["median_best_cost_at_s"] = hist
    return out


def _anytime_run(args, problem: Problem, goals, seed: int, limit: float,
                 checkpoints: list[float], fine) -> dict:
    """Our RRT* in anytime mode for ``limit`` seconds with a fresh checker."""
    checker = problem.new_checker(args.checker)
    planner = problem.planner(RRTStarOptions(time_limit_s=limit, anytime=True,
                                             max_iterations=ANYTIME_MAX_ITERATIONS),
                              checker=checker)
    res = planner.plan(_start(problem), goals, np.random.default_rng(seed), seed=seed)
    rec = {"seed": seed, "status": res.status.value, "solved": res.solved,
           "iterations": res.iterations, "wall_time_s": res.wall_time_s,
           "time_to_first_solution_s": res.time_to_first_solution_s,
           "tree_size": res.tree_size,
           "best_cost_history": [[t, i, c] for t, i, c in res.best_cost_history],
           "history": [{"t_s": t, "cost": (c if math.isfinite(c) else None)}
                       for t in checkpoints
                       for c in [history_cost_at(res.best_cost_history, t)]]}
    if res.solved:
        rec["best_cost"] = path_cost(problem.space, res.path)
        rec["planner_cost"] = res.cost
        rec["fine_recheck_free"] = verify_path(fine, res.path, res.times)
    return rec


def run_anytime(args, problem: Problem, seed_goals, ompl_ok: bool,
                progress: Callable[[str], None], *, fine=None) -> dict:
    """Anytime quality: best path cost after ``args.anytime`` s, ours vs OMPL RRTstar.

    Args:
        args: the parsed ``planner`` command line (``anytime``, ``checker``,
            ``ompl_goal_threshold``).
        problem: the scenario's problem.
        seed_goals: (seed, goal configurations or None when IK failed) per seed.
        ompl_ok: run OMPL's RRTstar too.
        progress: receives one-line progress messages.
        fine: the exact checker of the fine re-check (default: a new one at
            :data:`~highfive.constants.FINE_RECHECK_STEP`).
    """
    limit = float(args.anytime)
    checkpoints = anytime_checkpoints(limit)
    fine = fine if fine is not None else problem.exact_checker(FINE_RECHECK_STEP)
    ours: list[dict] = []
    theirs: list[dict] = []
    for s, goals in seed_goals:
        if goals is None:
            ours.append({"seed": s, "solved": False, "status": "invalid_goal"})
            if ompl_ok:
                theirs.append({"seed": s, "solved": False, "status": "invalid_goal"})
            continue
        rec = _anytime_run(args, problem, goals, s, limit, checkpoints, fine)
        ours.append(rec)
        progress(f"anytime seed {s} ours: {rec['status']}, best cost "
                 f"{rec.get('best_cost')}, {rec['iterations']} iterations")
        if ompl_ok:
            orec = run_ompl_anytime(problem.exact, problem.space, _start(problem), goals[0],
                                    limit, _steering_range(problem), args.ompl_goal_threshold,
                                    checkpoints)
            orec["seed"] = s
            theirs.append(orec)
            progress(f"anytime seed {s} ompl: {orec['status']}, best cost "
                     f"{orec.get('best_cost')} (own {orec.get('best_cost_ompl')})")
    out: dict[str, Any] = {"time_s": limit, "checkpoints_s": checkpoints,
                           "checker": args.checker,
                           "ours": {"summary": _anytime_summary(ours, checkpoints),
                                    "runs": ours}}
    if ompl_ok:
        out.update(_anytime_ompl_section(out, ours, theirs, checkpoints))
    out["notes"] = list(ANYTIME_NOTES)
    return out


def _anytime_ompl_section(out: dict, ours: list[dict], theirs: list[dict],
                          checkpoints: list[float]) -> dict:
    summ = _anytime_summary(theirs, checkpoints)
    own = [r["best_cost_ompl"] for r in theirs if r.get("solved")]
    summ["median_best_cost_ompl_metric"] = float(np.median(own)) if own else None
    ratios = [a["best_cost"] / b["best_cost"] for a, b in zip(ours, theirs, strict=True)
              if a.get("solved") and b.get("solved") and b["best_cost"] > 0]
    return {"ompl": {"summary": summ, "runs": theirs},
            "paired_best_cost_ratio_ours_over_ompl": {
                "pairs": len(ratios), "per_seed": ratios,
                "median": float(np.median(ratios)) if ratios else None,
                "min_max": [min(ratios), max(ratios)] if ratios else None},
            "median_best_cost_ratio_ours_over_ompl": ratio(
                out["ours"]["summary"]["median_best_cost"], summ["median_best_cost"])}


ANYTIME_NOTES = [
    "best_cost: length of the final path in OUR metric (ConfigurationSpace.distance, "
    "q3/q7 wrapped); OMPL's path is a polyline in R^7 executed straight (no wrap), so its "
    "cost is our metric's length of that motion (segments split under pi/2 per joint); "
    "best_cost_ompl is OMPL's own path length in R^7 for reference",
    "our planner: RRTStarOptions(time_limit_s=S, anytime=True, max_iterations=1e9) with "
    "the mission's IK goal set; OMPL RRTstar: cost threshold 0 (never satisfied) so it "
    "runs the whole S; OMPL reaches the first goal within --ompl-goal-threshold "
    "(goal_gap), ours reaches a goal exactly",
    "median_best_cost_at_s: median over seeds of the best cost known at t s (an unsolved "
    "seed counts as inf; None if the median is inf); ours from best_cost_history, "
    "OMPL's by calling solve once per checkpoint interval on the same planner",
    "the planners run one after the other on each seed (not interleaved); costs are not "
    "timings, but machine load changes how many iterations fit in S",
]
