#!/usr/bin/env python3
"""Two closed-loop runs, trial by trial: is the second worse, better, or a tie?

    python3 scripts/loop_compare.py --a /work/s19/K5-s*-t? --b /work/s19/K6-s*-t?

Reads each trial's `/sim/verdict` from the MCAP logs `untangle sim --out DIR` writes and
pairs the two runs' trials by their spec (tier, seed, policy): the same knot under two
HULKs. Prints each run's successes and failures by referee kind, then, on the paired
trials, how many the second won (succeeded where the first failed) and lost, with the
exact McNemar test on those discordant trials: under "no difference" each is a fair coin.
At 288 trials and ~91 % success, two training seeds of one recipe scored 260 and 265 of
288, so totals alone cannot rank such models; the discordant pairs and their p-values
say how much a difference means (models/README.md, "When a HULK ships").

Needs `mcap` (pip).
"""
import argparse
import collections
import glob
import json
import math
import sys

from mcap.exceptions import McapError
from mcap.reader import make_reader


def read_verdict(path):
    """The trial's /sim/verdict message, or None (with a warning naming the file) when
    the log has none or cannot be read, e.g. a trial still being written."""
    try:
        with open(path, "rb") as fh:
            for _, _, msg in make_reader(fh).iter_messages(topics=["/sim/verdict"]):
                return json.loads(msg.data)
    except (McapError, OSError, ValueError) as e:
        print(f"warning: {path}: unreadable, left out ({type(e).__name__}: {e})", file=sys.stderr)
        return None
    print(f"warning: {path}: no /sim/verdict (trial unfinished?), left out", file=sys.stderr)
    return None


def verdicts(dirs):
    """{(tier, seed, policy): 'ok' | 'void' | failure kind} over the trial logs in dirs."""
    out = {}
    for d in dirs:
        for f in sorted(glob.glob(f"{d}/*.mcap")):
            v = read_verdict(f)
            if v is None:
                continue
            spec, verdict = v["spec"], v["verdict"]
            key = (spec["tier"], spec["seed"], spec["policy"])
            if key in out:
                raise SystemExit(f"{f}: trial {key} appears twice in one run")
            if verdict["void"]:
                out[key] = "void"
            else:
                out[key] = "ok" if verdict["success"] else verdict["failure"]
    return out


def binomial_tail(k, n):
    """P(X >= k) for X ~ Binomial(n, 1/2)."""
    return sum(math.comb(n, i) for i in range(k, n + 1)) / 2**n


def mcnemar(won, lost):
    """Exact McNemar on the discordant pairs: (two-sided p, one-sided p that the second
    run is worse, i.e. P(lost or more | n = won + lost, fair coin))."""
    n = won + lost
    if n == 0:
        return 1.0, 1.0
    two = min(1.0, 2 * binomial_tail(max(won, lost), n))
    return two, binomial_tail(lost, n)


def summary(name, runs):
    ok = sum(1 for v in runs.values() if v == "ok")
    fails = collections.Counter(v for v in runs.values() if v != "ok")
    kinds = ", ".join(f"{k} {fails[k]}" for k in sorted(fails))
    return f"{name}: {ok} of {len(runs)} succeeded; failures {kinds or 'none'}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", nargs="+", required=True, help="the first run's --out dirs")
    ap.add_argument("--b", nargs="+", required=True, help="the second run's --out dirs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    a, b = verdicts(args.a), verdicts(args.b)
    both = sorted(set(a) & set(b))
    if not both:
        raise SystemExit("the two runs share no trial spec (tier, seed, policy)")
    won = sum(1 for k in both if b[k] == "ok" and a[k] != "ok")
    lost = sum(1 for k in both if b[k] != "ok" and a[k] == "ok")
    two, worse = mcnemar(won, lost)
    res = {
        "a_successes": sum(1 for k in both if a[k] == "ok"),
        "b_successes": sum(1 for k in both if b[k] == "ok"),
        "paired_trials": len(both),
        "b_won": won,
        "b_lost": lost,
        "mcnemar_p_two_sided": two,
        "p_b_worse_one_sided": worse,
        "unpaired_a": len(a) - len(both),
        "unpaired_b": len(b) - len(both),
    }
    if args.json:
        print(json.dumps(res, indent=1))
        return
    print(summary("a", a))
    print(summary("b", b))
    print(f"paired on {len(both)} trials: a {res['a_successes']}, b {res['b_successes']}; "
          f"b won {won}, lost {lost}; McNemar p = {two:.3f} (two-sided), "
          f"p(b worse) = {worse:.3f} (one-sided)")
    if res["unpaired_a"] or res["unpaired_b"]:
        print(f"not paired: {res['unpaired_a']} trials of a, {res['unpaired_b']} of b")


if __name__ == "__main__":
    main()
