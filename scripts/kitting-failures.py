#!/usr/bin/env python3
"""Where kitting's failed evaluation episodes put their blocks (docs/RESULTS.md, "Why kitting
fails at 64x32").

For each run folder given, reads the episode files of its last N evaluations
(episodes/eval-step-*.jsonl), and for every failed episode collects where each placed block ended,
from the features recorded after the place and the file's own proposition names
(`red_in_plate1`, ...): in its own plate, in another plate, on the table, or nowhere (none of its
propositions holds: on the container's wall or rim). Prints, per outcome, the share of failed
episodes with at least one such place.

Usage: scripts/kitting-failures.py [--last N] RUN_DIR...
"""
import argparse, collections, glob, json, os, re

GOAL = {"red": "plate1", "green": "plate2", "blue": "plate3"}


def outcome(propositions, features, colour):
    held = [p for i, p in enumerate(propositions) if p.startswith(colour + "_") and features >> i & 1]
    if not held:
        return "nowhere (no proposition of the block holds)"
    where = held[0].split("_", 2)[-1]
    if where == GOAL[colour]:
        return "its own plate"
    return "another plate" if where.startswith("plate") else where.replace("table", "the table")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--last", type=int, default=10, help="evaluations per run, the latest (default 10)")
    a = ap.parse_args()
    step = lambda f: int(re.search(r"eval-step-(\d+)\.jsonl$", f).group(1))
    counts, episodes, failed = collections.Counter(), 0, 0
    for run in a.runs:
        files = sorted(glob.glob(os.path.join(run, "episodes", "eval-step-*.jsonl")), key=step)[-a.last:]
        for f in files:
            for line in open(f):
                e = json.loads(line)
                episodes += 1
                if e["success"]:
                    continue
                failed += 1
                colours = [p.split("_")[0] for p in e["propositions"] if p.endswith("_on_table")]
                seen = {outcome(e["propositions"], s["features"], colours[s["outcome"]["block"]])
                        for s in e["steps"] if s["outcome"]["kind"] == "placed"}
                counts.update(seen)
    print(f"{episodes} episodes, {failed} failed")
    for k, v in counts.most_common():
        print(f"  failed episodes with a place ending in {k}: {v} ({100 * v / max(failed, 1):.0f}%)")


if __name__ == "__main__":
    main()
