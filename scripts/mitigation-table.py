#!/usr/bin/env python3
"""The README's mitigation table from a finished `campaigns/mitigation.json`
output folder (default reports/mitigation): per design and thrust level,
P(intertwist), P(tug attitude loss), P(tether slack) and P(any counted
risk) with 95% Wilson intervals, and McNemar's exact p of each design
against the first (the uncontrolled tow) on the same samples."""
import json
import sys

d = sys.argv[1] if len(sys.argv) > 1 else "reports/mitigation"
m = json.load(open(f"{d}/risk_map.json"))
ref = m["comparison"]["reference"]
pairs = {(v["variant"], l["thrust_n"], r["risk"]): r for v in m["comparison"]["variants"]
         for l in v["thrust_levels"] for r in l["risks"]}
risks = ["intertwist", "attitude_loss", "tether_slack", "any"]


def p_text(p):
    if p >= 0.001:
        return f"{p:.3f}"
    return f"{p:.0e}"


def cell(stat, name, f, risk):
    pr = 100 * stat["probability"]
    lo, hi = (100 * x for x in stat["wilson95"])
    s = f"{pr:.0f}% [{lo:.0f}–{hi:.0f}]"
    if name != ref:
        p = pairs[(name, f, risk)]["mcnemar_p"]
        s += f", p {p_text(p)}"
    return s


print("| design | F | intertwist | tug attitude loss | tether slack | any counted risk |")
print("| --- | --- | --- | --- | --- | --- |")
for v in m["variants"]:
    for lvl in v["thrust_levels"]:
        f = lvl["thrust_n"]
        cells = [cell(lvl["risks"][r], v["name"], f, r) for r in risks]
        print(f"| {v['name']} | {f:g} N | " + " | ".join(cells) + " |")
