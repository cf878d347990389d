#!/usr/bin/env python3
"""The source lines with most warp-state samples in an Nsight Compute
source page (`ncu -i rep --page source --csv --print-source cuda,sass`),
with their share of all samples and their two main stall reasons.

That CSV holds one table per source file: a "File Path" row, a "Line No"
header row, then per source line a row with the line's totals followed by
its SASS rows (no line number)."""
import collections
import csv
import sys


def main(path: str, top: int = 22) -> None:
    samples, source, reasons = collections.Counter(), {}, collections.defaultdict(collections.Counter)
    file_name, header = "?", None
    with open(path, newline="", errors="replace") as f:
        for rec in csv.reader(f):
            if not rec:
                continue
            if rec[0] == "File Path":
                file_name = rec[1].split("/")[-1]
            elif rec[0] == "Line No":
                header = rec
            elif header and rec[0].isdigit() and len(rec) == len(header):
                key = (file_name, int(rec[0]))
                count = lambda c: int(float(rec[c].replace(",", "") or 0)) if rec[c] not in ("", "-") else 0
                samples[key] += count(4)  # "Warp Stall Sampling (All Samples)"
                source[key] = rec[1].strip()
                for c, name in enumerate(header):
                    if name.startswith("stall_") and "Not Issued" not in name:
                        reasons[key][name[len("stall_"):]] += count(c)
    total = sum(samples.values())
    if not total:
        print(f"no warp-state samples found in {path}")
        return
    by_file = ", ".join(f"{name} {100 * n / total:.1f}%" for name, n in _by_file(samples).most_common())
    print(f"{total} warp-state samples; by file: {by_file}")
    for key, n in samples.most_common(top):
        why = ", ".join(f"{r} {v}" for r, v in reasons[key].most_common(2) if v)
        print(f"{100 * n / total:5.1f}%  {key[0]}:{key[1]:<5} {source[key][:64]:64}  {why}")


def _by_file(samples: collections.Counter) -> collections.Counter:
    files = collections.Counter()
    for (name, _), n in samples.items():
        files[name] += n
    return files


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 22)
