#!/usr/bin/python3
"""Where a process's resident memory is at its peak, mapping by mapping (docs/scale.md,
"Where the bytes go").

    /usr/bin/python3 bench/peak_maps.py [--runs 3] [--top 12] -- CMD [ARGS...]

Runs CMD (its output discarded) and samples /proc/PID/smaps every 2 ms; the sample with the
largest total Rss is the peak. Prints, for the median run by that total, the resident kB of
each mapping (shared libraries and the executable by file name, the malloc heap as [heap],
anonymous mappings as [anon]: thread stacks, Embree's and TBB's own mmaps), largest first,
and the sums of the libraries and of the rest. A sample can miss a peak shorter than 2 ms;
/usr/bin/time -v's "Maximum resident set size" (the kernel's high-water mark) is the check.
"""
import argparse
import collections
import os
import re
import subprocess
import sys
import time

MAP_LINE = re.compile(r"^[0-9a-f]+-[0-9a-f]+ ")


def sample(pid):
    """Rss kB per mapping name of `pid` now (None when the process is gone)."""
    try:
        with open("/proc/%d/smaps" % pid) as f:
            text = f.read()
    except OSError:
        return None
    per, name = collections.Counter(), None
    for line in text.splitlines():
        if MAP_LINE.match(line):
            parts = line.split()
            name = parts[5] if len(parts) > 5 else "[anon]"
        elif line.startswith("Rss:") and name is not None:
            per[name] += int(line.split()[1])
    return per


def peak(cmd):
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    best = collections.Counter()
    while p.poll() is None:
        per = sample(p.pid)
        if per is not None and sum(per.values()) > sum(best.values()):
            best = per
        time.sleep(0.002)
    if p.returncode != 0:
        sys.exit("peak_maps.py: %s exited %d" % (cmd[0], p.returncode))
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("cmd", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    cmd = a.cmd[1:] if a.cmd[:1] == ["--"] else a.cmd
    if not cmd:
        sys.exit("peak_maps.py: give a command after --")
    runs = sorted((peak(cmd) for _ in range(a.runs)), key=lambda per: sum(per.values()))
    per = runs[len(runs) // 2]
    exe = os.path.realpath(subprocess.run(["which", cmd[0]], capture_output=True, text=True).stdout.strip() or cmd[0])
    total = sum(per.values())
    print("peak resident %d kB (median of %d runs: %s)" % (
        total, len(runs), ", ".join(str(sum(r.values())) for r in runs)))
    for name, kb in per.most_common(a.top):
        print("%8d kB  %s" % (kb, os.path.basename(name) if name.startswith("/") else name))
    libs = sum(kb for name, kb in per.items() if name.startswith("/") and (".so" in name or name == exe))
    print("%8d kB  libraries and the executable (file-backed code and data)" % libs)
    print("%8d kB  the rest ([heap], [anon], other files)" % (total - libs))


if __name__ == "__main__":
    main()
