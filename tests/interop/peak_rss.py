"""Runs a command and prints its peak resident set size (getrusage of the
child: the largest RSS it reached, whatever it freed after) as one JSON
line: {"peak_rss_of": NAME, "peak_rss_kb": N, "rc": RC}. Linux counts this
Python's own memory (11-14 MB) in the child until it execs, so the figure
is at least that: an upper bound of the command's.

Usage: peak_rss.py NAME COMMAND [ARGS...]"""

import json
import resource
import subprocess
import sys

name, command = sys.argv[1], sys.argv[2:]
rc = subprocess.call(command)
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps({"peak_rss_of": name, "peak_rss_kb": peak, "rc": rc}), flush=True)
