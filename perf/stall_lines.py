#!/usr/bin/env python3
"""The source lines with most warp-state samples in an Nsight Compute
source-page CSV (`ncu -i rep --page source --csv --print-source cuda`),
with their share of all samples. The CSV may hold several files' tables,
each under its own header row."""
import csv
import sys


def main(path: str, top: int = 30) -> None:
    rows, header, file_name = [], None, "?"
    with open(path, newline="", errors="replace") as f:
        for rec in csv.reader(f):
            if not rec:
                continue
            if len(rec) == 1 and rec[0].strip():  # a file name or a note between tables
                file_name = rec[0].strip().split("/")[-1]
                continue
            if any("Sampling (All" in c for c in rec):
                header = rec
                continue
            if header is None or len(rec) != len(header):
                continue
            rows.append((file_name, dict(zip(header, rec))))
    if not rows:
        print(f"no source rows in {path}; its first lines:")
        with open(path, errors="replace") as f:
            for _, line in zip(range(20), f):
                print(line.rstrip()[:160])
        return
    col = next(c for c in header if "Sampling (All" in c)
    num = lambda s: float(s.replace(",", "") or 0)
    total = sum(num(r[col]) for _, r in rows) or 1.0
    line_col = next((c for c in header if c in ("#", "Line", "Line #")), header[0])
    src_col = next((c for c in header if c == "Source"), header[1])
    print(f"{'share':>6} {'samples':>8}  file:line  source   ({col}, {int(total)} samples)")
    for file_name, r in sorted(rows, key=lambda fr: -num(fr[1][col]))[:top]:
        print(f"{100 * num(r[col]) / total:5.1f}% {int(num(r[col])):>8}  {file_name}:{r[line_col]}  {r[src_col].strip()[:90]}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 22)
