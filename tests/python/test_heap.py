"""`import shaft` and the host process's heap (docs/python.md, "The process's heap"):
SHAFT_HEAP=huge (the default) marks the brk heap for transparent huge pages, as
shaft-render does for itself; SHAFT_HEAP=system leaves malloc alone; anything else is
refused at import with a one-line message."""
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

# What the child prints: whether a [heap] mapping of its own carries the kernel's
# "hg" (MADV_HUGEPAGE) flag after the import.
CHILD = """
import shaft
flags, name = [], None
for line in open('/proc/self/smaps'):
    head = line.split()
    if head and '-' in head[0] and len(head) >= 5:
        name = head[5] if len(head) > 5 else ''
    elif line.startswith('VmFlags:') and name == '[heap]':
        flags += line.split()[1:]
print('hg' in flags)
"""


def child(heap):
    env = dict(os.environ)
    env.pop("SHAFT_HEAP", None)
    if heap is not None:
        env["SHAFT_HEAP"] = heap
    return subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env)


def huge_pages_available():
    # prefer_huge_pages() also stands aside under an address-space limit (its pad would count).
    p = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    unlimited = resource.getrlimit(resource.RLIMIT_AS)[0] == resource.RLIM_INFINITY
    return unlimited and p.exists() and "[never]" not in p.read_text()


@pytest.mark.skipif(not huge_pages_available(), reason="no transparent huge pages, or an address-space limit")
@pytest.mark.parametrize("heap", [None, "huge"])
def test_default_heap_is_on_huge_pages(heap):
    p = child(heap)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "True"


def test_system_heap_is_left_alone():
    p = child("system")
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False"


def test_bad_value_is_refused_at_import():
    p = child("big")
    assert p.returncode != 0
    last = p.stderr.strip().splitlines()[-1]
    assert "SHAFT_HEAP: expected huge (the default) or system, found 'big'" in last
