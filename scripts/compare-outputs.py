#!/usr/bin/env python3
"""Compares two output folders of dlf-run / dlf-batch file by file: every file must exist in
both; images, PFM, PLY and other binary files must be byte-identical; JSON files must be equal
once wall-clock fields are removed (keys containing "seconds", ending in "_s", and "time"); Markdown tables
are compared without their time column. Prints one line per difference and exits 1 when any.

    scripts/compare-outputs.py OUT_BEFORE OUT_AFTER
"""
import json
import os
import sys


def strip_times(x):
    if isinstance(x, dict):
        return {k: strip_times(v) for k, v in x.items() if "seconds" not in k and k != "time" and not k.endswith("_s")}
    if isinstance(x, list):
        return [strip_times(v) for v in x]
    return x


def md_without_time(text):
    out = []
    for line in text.splitlines():
        if line.startswith("|") and "time" not in line:
            cells = line.split("|")
            # The dense table's last cell is the time per frame.
            if len(cells) == 9:
                cells = cells[:-2] + [""]
            line = "|".join(cells)
        out.append(line)
    return "\n".join(out)


def files(root):
    for d, _, names in os.walk(root):
        for n in names:
            yield os.path.relpath(os.path.join(d, n), root)


def main():
    a, b = sys.argv[1], sys.argv[2]
    fa, fb = set(files(a)), set(files(b))
    diffs = [f"only in {a}: {p}" for p in sorted(fa - fb)] + [f"only in {b}: {p}" for p in sorted(fb - fa)]
    same = 0
    for p in sorted(fa & fb):
        x, y = os.path.join(a, p), os.path.join(b, p)
        if p.endswith(".json"):
            ok = strip_times(json.load(open(x))) == strip_times(json.load(open(y)))
        elif p.endswith(".md"):
            ok = md_without_time(open(x).read()) == md_without_time(open(y).read())
        else:
            ok = open(x, "rb").read() == open(y, "rb").read()
        if ok:
            same += 1
        else:
            diffs.append(f"differs: {p}")
    for d in diffs:
        print(d)
    print(f"compare-outputs: {same} files equal, {len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
