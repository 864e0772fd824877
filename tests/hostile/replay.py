#!/usr/bin/env python3
"""Replays the hostile corpus (tests/hostile/<command>/NNN-name.json, each
with its expected outcome in NNN-name.expect) against any tcs binary and
classifies each case: ok (expected exit code and message), panic, hang
(over the time limit), abort (killed by a signal, e.g. a failed allocation
under the memory limit), or wrong (another exit code or message).

    python3 tests/hostile/replay.py path/to/tcs [--limit-s 10] [--mem-gib 4]

`cargo test --test it hostile::` is the check; this script gives the figures for
an older binary (how many of the cases it failed, and how).
"""
import argparse, os, resource, shutil, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.abspath(__file__))

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tcs")
    ap.add_argument("--limit-s", type=float, default=10.0)
    ap.add_argument("--mem-gib", type=float, default=4.0)
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args()
    a.tcs = os.path.abspath(a.tcs)
    mem = int(a.mem_gib * 2**30)

    def limits():
        resource.setrlimit(resource.RLIMIT_AS, (mem, mem))

    counts = {}
    tmp = tempfile.mkdtemp(prefix="tcs-replay-")
    cases = []
    for group in sorted(d for d in os.listdir(ROOT) if os.path.isdir(os.path.join(ROOT, d))):
        for name in sorted(os.listdir(os.path.join(ROOT, group))):
            if name.endswith(".expect"):
                fields = dict(l.split(": ", 1) for l in open(os.path.join(ROOT, group, name), encoding="utf-8").read().splitlines() if ": " in l)
                cases.append((os.path.join(group, name[: -len(".expect")] + ".json"), fields["command"], fields["exit"], fields["message"]))
    for n, (inp, cmd, code, frag) in enumerate(cases):
        out = os.path.join(tmp, f"out-{n}")
        os.makedirs(out)
        args = [x.replace("{file}", os.path.join(ROOT, inp)).replace("{out}", out) for x in cmd.split(" ")]
        try:
            p = subprocess.run([a.tcs] + args, cwd=out, capture_output=True, timeout=a.limit_s,
                               preexec_fn=limits, stdin=subprocess.DEVNULL)
            text = (p.stdout + p.stderr).decode("utf-8", "replace")
            if "panicked" in text:
                kind = "panic"
            elif p.returncode < 0:
                kind = "abort"
            elif p.returncode == int(code) and frag in text:
                kind = "ok"
            else:
                kind = "wrong"
        except subprocess.TimeoutExpired:
            kind, text, p = "hang", "", None
        counts[kind] = counts.get(kind, 0) + 1
        if a.verbose and kind != "ok":
            rc = p.returncode if p is not None else None
            print(f"{kind:5} exit {rc} (expected {code}) {inp} `{cmd}`: {text.strip()[:160]!r}")
        shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(tmp, ignore_errors=True)
    print(", ".join(f"{k} {v}" for k, v in sorted(counts.items())), f"of {sum(counts.values())} cases")

if __name__ == "__main__":
    sys.exit(main())
