#!/usr/bin/env python3
"""make mutate: mutation testing of the fixed-point core (issue 42).

Each mutant is one change to one line of common/src/*.c, drawn from a catalogue of operators:
  rel      a comparison flipped at its boundary (< <=, > >=) or inverted (== !=)
  logic    && for || and back
  arith    a binary + for - and back, * for / and back
  shift    a shift's constant count changed by one either way (x >> 8 -> x >> 7, x >> 9)
  const    an integer literal n changed to n + 1, n - 1 or 2n (n >= 1; not in #include, #define or sizes)
  round    a rounding term dropped: "+ (1 << (s - 1))", "+ den / 2", "+ 128" before a shift
  delete   an expression statement (an assignment, an increment, a call) removed
Mutants are built into a copy of the tree under build/mutate/tree (the sanitized test objects of make test are
copied in, so only the mutated file is compiled and its suites relinked) and run against the suites that use
the core, fastest first; the first suite that fails (or crashes, or runs past the time limit) kills the mutant.
A mutant that does not compile is discarded as still-born. A mutant named in tools/mutate_equivalent.txt
("FILE:LINE OPERATOR BEFORE -> AFTER # reason") is reported as equivalent, with its reason.

  MUTANTS=N       a sample of N mutants (seeded: MUTATE_SEED, default 1), for a quick look; 0 = all of them
  MUTATE_FILES    the files to mutate (default common/src/*.c)
  MUTATE_REPORT_ONLY=1  the last run's report written again (after tools/mutate_equivalent.txt was edited)
Writes build/mutate/report.md and report.json: each mutant, its diff, which suite killed it, the survivors,
and the score per file. Exits 0 (a report, not a gate).
"""
import glob
import json
import os
import random
import re
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "build", "mutate")
TREE = os.path.join(OUT, "tree")
# the suites, fastest first, as make test builds and runs them (build/test/...)
SUITES = ["test_bounds", "test_qmath", "test_fit", "test_link", "test_store", "replay_core", "replay_link", "replay_pblock",
          "host_test_engines", "host_test_contract", "host_test_photometric", "host_test_center_sigma",
          "host_test_correction", "test_detect", "test_fw"]
# what a suite runs besides itself (host_test_contract runs the command line)
NEEDS = {"host_test_contract": ["build/test/ballcal"]}
TARGETS = ["build/test/" + s for s in SUITES] + sorted({t for v in NEEDS.values() for t in v})
TIME_LIMIT = 120  # seconds a suite may run under a mutant (the slowest takes 8 s unmutated)


def code_spans(line, in_comment):
    """The parts of a C line outside comments and string literals: (list of (start, end), in_comment after)."""
    spans, i, start, n = [], 0, None, len(line)
    while i < n:
        if in_comment:
            j = line.find("*/", i)
            if j < 0:
                return spans, True
            i, in_comment = j + 2, False
            continue
        if start is None:
            start = i
        if line.startswith("/*", i):
            spans.append((start, i)); start = None; in_comment = True; i += 2; continue
        if line.startswith("//", i):
            spans.append((start, i)); return spans, False
        if line[i] in "\"'":
            q = line[i]; spans.append((start, i)); start = None; i += 1
            while i < n and line[i] != q:
                i += 2 if line[i] == "\\" else 1
            i += 1; continue
        i += 1
    if start is not None:
        spans.append((start, n))
    return spans, in_comment


PATTERNS = [
    ("rel", re.compile(r"(?<![<>=!-])<=(?!=)"), ["<"]),
    ("rel", re.compile(r"(?<![<>=!-])>=(?!=)"), [">"]),
    ("rel", re.compile(r"(?<![<>-])<(?![<=])"), ["<="]),
    ("rel", re.compile(r"(?<![<>-])>(?![>=])"), [">="]),
    ("rel", re.compile(r"=="), ["!="]),
    ("rel", re.compile(r"!="), ["=="]),
    ("logic", re.compile(r"&&"), ["||"]),
    ("logic", re.compile(r"\|\|"), ["&&"]),
    ("arith", re.compile(r"(?<=[\w)\]]) \+ (?=[\w(])"), [" - "]),
    ("arith", re.compile(r"(?<=[\w)\]]) - (?=[\w(])"), [" + "]),
    ("arith", re.compile(r"(?<=[\w)\]]) \* (?=[\w(])"), [" / "]),
    ("arith", re.compile(r"(?<=[\w)\]]) / (?=[\w(])"), [" * "]),
]
SHIFT = re.compile(r"(<<|>>)\s*(\d+)u?\b")
CONST = re.compile(r"(?<![\w.])(\d+)(u|U|ull|ULL|ll|LL)?(?![\w.])")
ROUND = [re.compile(r"\s*\+\s*\(\(?(?:u?int64_t|uint64_t|int32_t|uint32_t)?\)?\s*1u?\s*<<\s*\([^()]*\)\)\)?"),
         re.compile(r"\s*\+\s*\w+\s*/\s*2u?\b"), re.compile(r"\s*\+\s*(?:128|32768|0x8000)u?\b(?=\)?\s*>>)")]
STMT = re.compile(r"^\s*[A-Za-z_][\w\[\]\.>-]*(?:\s*(?:\+\+|--|[-+*/|&^]?=(?!=)))|^\s*(?:\+\+|--)\w|^\s*bc_\w+\(.*\);\s*$")
DECL = re.compile(r"^\s*(?:const\s+)?(?:static\s+)?(?:u?int(?:8|16|32|64)_t|int|unsigned|bc_\w+_t|bc_\w+|size_t|char)\b[\s*]")


def mutants_of(path):
    rel = os.path.relpath(path, ROOT)
    out = []
    in_comment = False
    for ln, line in enumerate(open(path).read().split("\n"), 1):
        spans, in_comment_after = code_spans(line, in_comment)
        in_comment = in_comment_after
        stripped = line.strip()
        if not spans or stripped.startswith("#") or "assert" in line:
            continue
        code = lambda a, b: any(s <= a and b <= e for s, e in spans)
        def add(op, a, b, new):
            after = line[:a] + new + line[b:]
            if after != line:
                out.append({"file": rel, "line": ln, "op": op, "before": line, "after": after})
        for op, rx, subs in PATTERNS:
            for m in rx.finditer(line):
                if code(m.start(), m.end()):
                    for s in subs:
                        add(op, m.start(), m.end(), s)
        for m in SHIFT.finditer(line):
            if code(m.start(), m.end()):
                k = int(m.group(2))
                for d in (-1, 1):
                    if 0 <= k + d < 64:
                        add("shift", m.start(2), m.end(2), str(k + d))
        if not re.search(r"\[\s*\d+\s*\]\s*[;=,)]", line):  # not an array's size
            for m in CONST.finditer(line):
                if not code(m.start(), m.end()):
                    continue
                if m.start() > 0 and line[m.start() - 1] in "<>" and line[max(0, m.start() - 2):m.start()] in ("<<", ">>"):
                    continue  # shift counts: the shift operator's
                n = int(m.group(1))
                if n < 1 or n > 1 << 31:
                    continue
                suf = m.group(2) or ""
                for v in (n + 1, n - 1, 2 * n):
                    add("const", m.start(), m.end(), str(v) + suf)
        for rx in ROUND:
            for m in rx.finditer(line):
                if code(m.start(), m.end()):
                    add("round", m.start(), m.end(), "")
        if STMT.search(line) and line.rstrip().endswith(";") and not DECL.search(line) \
                and not stripped.startswith("return") and "BC_TRY" not in line:
            indent = line[:len(line) - len(line.lstrip())]
            out.append({"file": rel, "line": ln, "op": "delete", "before": line, "after": indent + ";"})
    return out


def sh(cmd, cwd, timeout=None):
    return subprocess.run(cmd, cwd=cwd, shell=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          timeout=timeout, text=True)


def prepare():
    """The tree's copy with make test's objects, so that a mutant compiles one file."""
    if not os.path.exists(os.path.join(ROOT, "build", "test", "test_detect")):
        sys.exit("mutate: build/test has no suites: run make test first (its objects are reused)")
    os.makedirs(OUT, exist_ok=True)
    shutil.rmtree(TREE, ignore_errors=True)
    os.makedirs(TREE)
    files = sh("git ls-files", ROOT).stdout.split()
    for f in files:
        d = os.path.join(TREE, os.path.dirname(f))
        os.makedirs(d, exist_ok=True)
        if os.path.isfile(os.path.join(ROOT, f)):
            shutil.copy2(os.path.join(ROOT, f), os.path.join(TREE, f))
    # the objects, keeping their times (newer than the sources' copies, so make rebuilds nothing)
    r = sh(f"cp -a {ROOT}/build/test {TREE}/build/ 2>/dev/null || (mkdir -p {TREE}/build && cp -a {ROOT}/build/test {TREE}/build/)", ROOT)
    if r.returncode:
        sys.exit("mutate: cannot copy build/test: " + r.stdout)
    r = sh("make -s --no-print-directory " + " ".join(TARGETS), TREE, timeout=3600)
    if r.returncode:
        sys.exit("mutate: the unmutated suites do not build in the copy:\n" + r.stdout[-3000:])
    for s in SUITES:
        r = sh(f"build/test/{s}", TREE, timeout=TIME_LIMIT)
        if r.returncode:
            sys.exit(f"mutate: {s} fails unmutated: fix the tree first\n" + r.stdout[-2000:])


def run_mutant(m):
    path = os.path.join(TREE, m["file"])
    orig = open(path).read()
    lines = orig.split("\n")
    lines[m["line"] - 1] = m["after"]
    try:
        open(path, "w").write("\n".join(lines))
        t0 = time.time()
        # one make for every suite (reading the Makefile costs seconds; its -j2 links them two at a time)
        r = sh("make -s --no-print-directory " + " ".join(TARGETS), TREE, timeout=900)
        if r.returncode:
            return "stillborn", None, time.time() - t0
        for s in SUITES:
            try:
                r = sh(f"build/test/{s}", TREE, timeout=TIME_LIMIT)
            except subprocess.TimeoutExpired:
                return "killed", s + " (time limit)", time.time() - t0
            if r.returncode:
                return "killed", s, time.time() - t0
        return "survived", None, time.time() - t0
    finally:
        open(path, "w").write(orig)  # a fresh time: the next build compiles the original again


def load_equivalent():
    equiv = {}
    eq_path = os.path.join(ROOT, "tools", "mutate_equivalent.txt")
    if os.path.exists(eq_path):
        for line in open(eq_path):
            line = line.strip()
            if line and not line.startswith("#") and " # " in line:
                key, why = line.split(" # ", 1)
                equiv[key.strip()] = why.strip()
    return equiv


def key_of(m):
    return f'{m["file"]}:{m["line"]} {m["op"]} {m["before"].strip()} -> {m["after"].strip()}'


def main():
    if os.environ.get("MUTATE_REPORT_ONLY"):
        # the last run's report again, with tools/mutate_equivalent.txt as it is now
        j = json.load(open(os.path.join(OUT, "report.json")))
        equiv = load_equivalent()
        for m in j["run"]:
            if m["status"] == "survived" and key_of(m) in equiv:
                m["status"], m["why"] = "equivalent", equiv[key_of(m)]
        report(j["run"], [None] * j["total_mutants"])
        return
    files = os.environ.get("MUTATE_FILES", "").split() or sorted(glob.glob(os.path.join(ROOT, "common/src/*.c")))
    allm = []
    for f in files:
        allm += mutants_of(os.path.join(ROOT, f) if not os.path.isabs(f) else f)
    n = int(os.environ.get("MUTANTS", "100"))
    rnd = random.Random(int(os.environ.get("MUTATE_SEED", "1")))
    pick = allm if n <= 0 or n >= len(allm) else sorted(rnd.sample(allm, n), key=lambda m: (m["file"], m["line"]))
    equiv = load_equivalent()
    print(f"mutate: {len(allm)} mutants in {len(files)} files; running {len(pick)} against {len(SUITES)} suites")
    prepare()
    t_start = time.time()
    for i, m in enumerate(pick, 1):
        key = key_of(m)
        if key in equiv:
            m["status"], m["killed_by"], m["why"] = "equivalent", None, equiv[key]
        else:
            m["status"], m["killed_by"], m["seconds"] = run_mutant(m)
        left = (time.time() - t_start) / i * (len(pick) - i)
        print(f"mutate: [{i}/{len(pick)}] {m['file']}:{m['line']} {m['op']}: {m['status']}"
              f"{' by ' + m['killed_by'] if m.get('killed_by') else ''} (about {left / 60:.0f} min left)", flush=True)
    report(pick, allm)


def report(pick, allm):
    by_file = {}
    for m in pick:
        f = by_file.setdefault(m["file"], {"killed": 0, "survived": 0, "stillborn": 0, "equivalent": 0})
        f[m["status"]] += 1
    tot = {k: sum(f[k] for f in by_file.values()) for k in ("killed", "survived", "stillborn", "equivalent")}
    score = lambda f: f["killed"] / max(1, f["killed"] + f["survived"])
    lines = ["# Mutation report (`make mutate`)", "",
             f"{len(pick)} of {len(allm)} mutants run (MUTANTS={os.environ.get('MUTANTS', '100')}, seed "
             f"{os.environ.get('MUTATE_SEED', '1')}); suites: {', '.join(SUITES)}.", "",
             f"**Score: {tot['killed']} killed of {tot['killed'] + tot['survived']} non-equivalent mutants that compile "
             f"({score(tot) * 100:.0f} %)**; {tot['stillborn']} did not compile, {tot['equivalent']} equivalent.", "",
             "| file | killed | survived | score | did not compile | equivalent |", "|---|---|---|---|---|---|"]
    for f, c in sorted(by_file.items()):
        lines.append(f"| {f} | {c['killed']} | {c['survived']} | {score(c) * 100:.0f} % | {c['stillborn']} | {c['equivalent']} |")
    lines += ["", "## Survivors", ""]
    for m in pick:
        if m["status"] == "survived":
            lines += [f"- `{m['file']}:{m['line']}` ({m['op']})", "  ```diff", f"  - {m['before'].strip()}",
                      f"  + {m['after'].strip()}", "  ```"]
    lines += ["", "## Equivalent", ""]
    for m in pick:
        if m["status"] == "equivalent":
            lines.append(f"- `{m['file']}:{m['line']}` {m['before'].strip()} -> {m['after'].strip()}: {m['why']}")
    lines += ["", "## Killed", "", "| mutant | operator | killed by |", "|---|---|---|"]
    for m in pick:
        if m["status"] == "killed":
            lines.append(f"| `{m['file']}:{m['line']}` `{m['after'].strip()[:70]}` | {m['op']} | {m['killed_by']} |")
    open(os.path.join(OUT, "report.md"), "w").write("\n".join(lines) + "\n")
    json.dump({"total_mutants": len(allm), "run": pick, "by_file": by_file, "totals": tot},
              open(os.path.join(OUT, "report.json"), "w"), indent=1)
    print("\n".join(lines[:9 + len(by_file)]))
    print(f"mutate: report in {os.path.relpath(OUT, ROOT)}/report.md")


if __name__ == "__main__":
    main()
