#!/usr/bin/env python3
"""Checks the library's stage rule (docs/architecture.md): a file under
libshaft/{include/shaft,src}/<stage>/ includes headers of its own stage and of the stages
below it only, and private headers only from its own folder. Prints every violation as
FILE:LINE: message and exits 1 if there is one; run by CTest as `layering`."""
import pathlib
import re
import sys

# stage -> the stages it may include (its own included)
ALLOWED = {
    "core": {"core"},
    "sun05": {"sun05", "core"},
    "io": {"io", "core"},
    "bake": {"bake", "io", "core"},
    "render": {"render", "sun05", "io", "core"},
}
INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"')


def check(root: pathlib.Path) -> list:
    problems = []
    lib = root / "libshaft"
    for base in (lib / "include" / "shaft", lib / "src"):
        for path in sorted(base.rglob("*")):
            if path.suffix not in (".h", ".cpp") or not path.is_file():
                continue
            rel = path.relative_to(base)
            if len(rel.parts) != 2 or rel.parts[0] not in ALLOWED:
                problems.append(f"{path}:1: not inside a stage folder ({', '.join(ALLOWED)})")
                continue
            stage = rel.parts[0]
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                target = m.group(1)
                parts = target.split("/")
                if parts[0] == "shaft":
                    if len(parts) != 3 or parts[1] not in ALLOWED:
                        problems.append(f"{path}:{number}: \"{target}\" is not a staged public header")
                    elif parts[1] not in ALLOWED[stage]:
                        problems.append(f"{path}:{number}: stage {stage} includes \"{target}\" "
                                        f"of stage {parts[1]} (allowed: {', '.join(sorted(ALLOWED[stage]))})")
                elif len(parts) != 1 or not (path.parent / target).is_file():
                    problems.append(f"{path}:{number}: private header \"{target}\" is not in {path.parent}")
    return problems


def self_test() -> int:
    """The checker must be able to fail: a tiny tree with one upward include and one
    stray private header must give exactly those two violations."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        t = pathlib.Path(tmp)
        (t / "libshaft/include/shaft/core").mkdir(parents=True)
        (t / "libshaft/src/io").mkdir(parents=True)
        (t / "libshaft/include/shaft/core/a.h").write_text('#include "shaft/render/r.h"\n')
        (t / "libshaft/src/io/b.cpp").write_text('#include "shaft/core/a.h"\n#include "missing.h"\n')
        found = check(t)
    ok = len(found) == 2 and "stage core includes" in found[0] and "private header" in found[1]
    print("check_layers self-test:", "ok" if ok else f"FAILED: {found}")
    return 0 if ok else 1


def run_checker(name: str, check, self_test, noun: str) -> int:
    """The command line of a tree checker (this one, check_text.py): `--self-test`, or the
    tree at argv[1] (default: this repository), its problems printed one a line and counted;
    exit 1 when there is one."""
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
    problems = check(root)
    for p in problems:
        print(p)
    print(f"{name}: {len(problems)} {noun}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(run_checker("check_layers", check, self_test, "violation(s)"))
