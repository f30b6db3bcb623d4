#!/usr/bin/env python3
"""Self time per op from a Chrome trace (test3r bench --trace), as a table comparable with the
profiler table of ../shared/tools/upstream_bench/bench.py --profile: for each complete event
("ph": "X") the time not covered by the events nested inside it on the same thread, summed by name.

  scripts/trace_table.py TRACE.json [--top N]
"""
import argparse, collections, json

ap = argparse.ArgumentParser()
ap.add_argument("trace")
ap.add_argument("--top", type=int, default=25)
args = ap.parse_args()
with open(args.trace) as f:
    data = json.load(f)
events = data["traceEvents"] if isinstance(data, dict) else data
by_thread = collections.defaultdict(list)
for e in events:
    if e.get("ph") == "X" and "dur" in e:
        by_thread[(e.get("pid"), e.get("tid"))].append(e)
self_us = collections.Counter()
calls = collections.Counter()
span = 0.0
for evs in by_thread.values():
    evs.sort(key=lambda e: (e["ts"], -e["dur"]))
    stack = []  # [event, time of children]
    for e in evs:
        while stack and e["ts"] >= stack[-1][0]["ts"] + stack[-1][0]["dur"]:
            done, child = stack.pop()
            self_us[done["name"]] += done["dur"] - child
        if stack:
            stack[-1][1] += e["dur"]
        else:
            span += e["dur"]
        stack.append([e, 0.0])
        calls[e["name"]] += 1
    while stack:
        done, child = stack.pop()
        self_us[done["name"]] += done["dur"] - child
total = sum(self_us.values())
print(f"{'op':40s} {'self s':>8s} {'share':>6s} {'calls':>6s}")
for name, us in self_us.most_common(args.top):
    print(f"{name[:40]:40s} {us / 1e6:8.3f} {100 * us / total:5.1f}% {calls[name]:6d}")
print(f"{'total in ops':40s} {total / 1e6:8.3f}")
