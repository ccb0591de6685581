#!/usr/bin/env python3
"""One findings table for a run of suites/paper/.

    python3 scripts/paper-findings.py OUT      (OUT as scripts/time-paper-suites.sh writes it)

Reads OUT/<suite>/run.json for every suite of suites/paper/ and prints, as
Markdown, every claim with the paper's two numbers, ours, the difference with
its 95 % CI, the p-value, the number of seeds and the verdict, then the axes
a paired cell has not learnt, then one line "k of n reproduced, m reversed,
r inconclusive" over the suites that have finished. A suite without a
run.json is listed as not run, so a partial run is never read as a whole
one. The verdicts are octbench's own (docs/findings.md); this only gathers.
"""
import json
import math
import os
import sys

SUITES = ["label_split", "representations", "markers", "architectures", "links", "occlusion",
          "baseline"]
UNITS = {"position": "µm", "orientation": "°"}
AXES = {"t_x": "x", "t_y": "y", "t_z": "z", "theta_x": "θx", "theta_y": "θy", "theta_z": "θz"}


def acc_text(acc):
    # rounded down, as octbench prints it: 0.4996 is not shown as the 0.50 line
    return f"{math.floor(acc * 100) / 100:.2f}"


def num(x, digits):
    return "–" if x is None else f"{x:.{digits}f}"


def main(argv):
    if len(argv) != 2 or argv[1].startswith("-"):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out = argv[1]
    if not os.path.isdir(out):
        print(f"paper-findings: {out}: no such folder (give the OUT of "
              "scripts/time-paper-suites.sh)", file=sys.stderr)
        return 2
    rows, notes, missing = [], [], []
    counts = {"reproduced": 0, "reversed": 0, "inconclusive": 0, "not run": 0}
    for suite in SUITES:
        path = os.path.join(out, suite, "run.json")
        if not os.path.exists(path):
            missing.append(suite)
            continue
        try:
            with open(path, encoding="utf-8") as f:
                run = json.load(f)
        except (OSError, ValueError) as e:
            print(f"paper-findings: {path}: cannot be read ({e}); rerun "
                  f"`octbench report {os.path.join(out, suite)}`", file=sys.stderr)
            return 2
        failed = [c.get("name", "?") for c in run.get("cells", []) if c.get("status") != "ok"]
        if failed:
            notes.append(f"{suite}: {len(failed)} cell(s) not ok: {', '.join(failed)}")
        for fd in run.get("findings", {}).get("findings", []):
            verdict = fd.get("verdict", "not run")
            counts[verdict] = counts.get(verdict, 0) + 1
            part = fd.get("metric", "").split(".")[0]
            unit = UNITS.get(part, "")
            digits = 2 if part == "position" else 3
            paper = fd.get("paper") or [None, None]
            ours = fd.get("ours") or [None, None]
            d = fd.get("difference") or {}
            ci = d.get("ci95") or [None, None]
            seeds = len(fd.get("seeds", []))
            p = d.get("p")
            rows.append(
                f"| {suite} | {fd.get('text', '')} | {num(paper[0], digits)} / "
                f"{num(paper[1], digits)} | {num(ours[0], digits)} / {num(ours[1], digits)} | "
                f"{num(d.get('mean'), digits)} {unit} [{num(ci[0], digits)}, {num(ci[1], digits)}]"
                f" | {'–' if p is None else f'{p:.2g}'} | {seeds} | {verdict} |")
            for sd in fd.get("seeds", []):
                mean, med = sd.get("difference"), sd.get("median_difference")
                if sd.get("better_wins", -1) >= 0 and mean and med and (med > 0) != (mean > 0):
                    notes.append(
                        f"{fd.get('text', '')}: seed {sd.get('seed')}: median per-volume "
                        f"difference {med:.{digits}f} {unit}, the better side lower on "
                        f"{sd['better_wins']} of {sd.get('volumes')} volumes: a few volumes "
                        "carry the mean")
            unlearnt = {}
            for u in fd.get("unlearnt", []):
                axis = AXES.get(u["axis"], u["axis"])
                unlearnt.setdefault(u["cell"], []).append(f"{axis} {acc_text(u['acc'])}")
            if unlearnt:
                notes.append(f"{fd.get('text', '')}: axes not learnt (aCC below 0.5): " + "; ".join(
                    f"{c}: {', '.join(a)}" for c, a in sorted(unlearnt.items())))
    print("| suite | finding | paper (better / worse) | ours (better / worse) | "
          "difference [95 % CI] | p | seeds | verdict |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    n = sum(counts.values())
    print()
    print(f"{counts['reproduced']} of {n} reproduced, {counts['reversed']} reversed, "
          f"{counts['inconclusive']} inconclusive"
          + (f", {counts['not run']} not run" if counts["not run"] else "")
          + (f"; suites not run: {', '.join(missing)}" if missing else ""))
    for note in notes:
        print(f"- {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
