#!/usr/bin/env python3
"""Fit the `prior` planner's weights to the oracle's choices (standard library only).

Input: the JSON lines of `gsnav eval --decisions FILE` (one planning decision per line: the
frontiers offered, each with the prior planner's score terms and the simulator's ground truth,
and the oracle frontier: the one whose path plus geodesic distance to the nearest goal view
point is shortest).

Model: a conditional logit over the frontiers of a decision,
    P(frontier j) = exp(w . x_j) / sum_k exp(w . x_k),
    x = (target presence, room gain, unobserved share, unexplored m^2 (capped), -path m),
the same linear score the planner uses (`PriorTerms::score`). The weights maximise the
log-likelihood of the oracle's choices, kept >= 0 (the planner's config requires it), with a
small L2 penalty. Only the ratios matter to the planner's argmax, so the printed weights are
scaled to keep `distance_per_m` at the run's value.

Reported for the choices the run's planner made (any planner: prior, nearest, random or a VLM)
and per weight set (the run's and the fitted): how often the choice (the score's argmax) is the
oracle's frontier, and the mean regret: oracle cost of the choice minus the best oracle cost (m).
The oracle is greedy (one decision ahead): weights that match it better need not find more
targets in the closed loop (on development houses 300-349 at 150 steps the fitted weights lost
4 SR points to the defaults), so test fitted weights with `gsnav eval`.
Decisions are split by episode into a fitting half and a held-out half (even / odd episode
index), and the fit is also reported on the held-out half.

Usage: scripts/fit_prior.py decisions.jsonl [--current 4.0,1.5,0.5,0.04,0.15]
"""

import argparse
import json
import math

NAMES = ["target_seen", "room", "unobserved", "unknown_area_per_m2", "distance_per_m"]


def features(f):
    t = f["prior_terms"]
    return [t["target_presence"], t["room_gain"], t["unobserved_share"], t["unknown_area_m2"], -t["path_length_m"]]


def load(path):
    decisions = []
    with open(path) as fh:
        for line in fh:
            if not line.strip():
                continue
            d = json.loads(line)
            fs = [f for f in d["frontiers"] if f.get("oracle_cost_m") is not None and all(math.isfinite(v) for v in features(f))]
            if len(fs) < 2:
                continue
            best = min(f["oracle_cost_m"] for f in fs)
            xs = [features(f) for f in fs]
            costs = [f["oracle_cost_m"] for f in fs]
            label = costs.index(best)
            ids = [f["frontier_id"] for f in fs]
            chosen = ids.index(d["chosen_frontier"]) if d.get("chosen_frontier") in ids else None
            decisions.append({"episode": d["scene_id"] + "#" + d["episode_id"], "xs": xs, "costs": costs, "label": label, "chosen": chosen, "planner": d.get("planner", "?")})
    return decisions


def argmax_score(w, xs):
    scores = [sum(wi * xi for wi, xi in zip(w, x)) for x in xs]
    return scores.index(max(scores))


def evaluate(w, decisions):
    hits, regret = 0, 0.0
    for d in decisions:
        j = argmax_score(w, d["xs"])
        hits += j == d["label"]
        regret += d["costs"][j] - d["costs"][d["label"]]
    n = max(len(decisions), 1)
    return hits / n, regret / n


def log_likelihood_and_grad(w, decisions, l2):
    ll, grad = 0.0, [0.0] * len(w)
    for d in decisions:
        scores = [sum(wi * xi for wi, xi in zip(w, x)) for x in d["xs"]]
        m = max(scores)
        exps = [math.exp(s - m) for s in scores]
        z = sum(exps)
        ll += scores[d["label"]] - m - math.log(z)
        for i in range(len(w)):
            expected = sum(e * x[i] for e, x in zip(exps, d["xs"])) / z
            grad[i] += d["xs"][d["label"]][i] - expected
    n = max(len(decisions), 1)
    ll = ll / n - l2 * sum(wi * wi for wi in w)
    grad = [g / n - 2 * l2 * wi for g, wi in zip(grad, w)]
    return ll, grad


def fit(decisions, start, l2=1e-3, iterations=400):
    """Projected gradient ascent (with backtracking) in standardised features."""
    k = len(start)
    values = [[x[i] for d in decisions for x in d["xs"]] for i in range(k)]
    std = []
    for v in values:
        mean = sum(v) / max(len(v), 1)
        sd = math.sqrt(sum((a - mean) ** 2 for a in v) / max(len(v), 1))
        std.append(sd if sd > 1e-9 else 1.0)
    scaled = [{**d, "xs": [[x[i] / std[i] for i in range(k)] for x in d["xs"]]} for d in decisions]
    w = [wi * si for wi, si in zip(start, std)]
    ll, g = log_likelihood_and_grad(w, scaled, l2)
    step = 1.0
    for _ in range(iterations):
        while step > 1e-8:
            trial = [max(0.0, wi + step * gi) for wi, gi in zip(w, g)]
            tll, tg = log_likelihood_and_grad(trial, scaled, l2)
            if tll >= ll:
                break
            step /= 2
        if step <= 1e-8 or tll - ll < 1e-10:
            break
        w, ll, g = trial, tll, tg
        step *= 1.5
    return [wi / si for wi, si in zip(w, std)], ll


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("decisions")
    ap.add_argument("--current", default="4.0,1.5,0.5,0.04,0.15", help="the run's weights: " + ",".join(NAMES))
    args = ap.parse_args()
    current = [float(v) for v in args.current.split(",")]
    decisions = load(args.decisions)
    episodes = sorted({d["episode"] for d in decisions})
    held = {e for i, e in enumerate(episodes) if i % 2 == 1}
    train = [d for d in decisions if d["episode"] not in held]
    test = [d for d in decisions if d["episode"] in held]
    print(f"{len(decisions)} decisions with at least two frontiers, {len(episodes)} episodes ({len(train)} fitting, {len(test)} held out)")
    fitted_half, _ = fit(train, current)
    fitted_all, ll = fit(decisions, current)
    scale = current[4] / fitted_all[4] if fitted_all[4] > 0 else 1.0
    print("\n| weights | set | decisions | oracle's frontier chosen (%) | mean regret (m) |")
    print("|---|---|---:|---:|---:|")
    made = [d for d in decisions if d["chosen"] is not None]
    if made:
        hits = sum(d["chosen"] == d["label"] for d in made)
        regret = sum(d["costs"][d["chosen"]] - d["costs"][d["label"]] for d in made) / len(made)
        planners = ", ".join(sorted({d["planner"] for d in made}))
        print(f"| the run's choices ({planners}) | all | {len(made)} | {100 * hits / len(made):.1f} | {regret:.2f} |")
    for name, w in [("run's", current), ("fitted on the fitting half", fitted_half), ("fitted on all", fitted_all)]:
        for set_name, ds in [("fitting half", train), ("held out", test), ("all", decisions)]:
            acc, reg = evaluate(w, ds)
            print(f"| {name} | {set_name} | {len(ds)} | {100 * acc:.1f} | {reg:.2f} |")
    print(f"\nfitted on all (log-likelihood per decision {ll:.3f}), scaled to distance_per_m = {current[4]}:\n")
    print("[navigator.prior]")
    for n, v in zip(NAMES, fitted_all):
        print(f"{n} = {v * scale:.4g}")


if __name__ == "__main__":
    main()
