#!/usr/bin/env python3
"""Checks every git-tracked text file for two things a reader must never meet:

- merge-conflict markers: a line starting with seven '<' and a space, a line of exactly seven
  '=' between such a start and its end, or a line starting with seven '>' and a space;
- citations of files that are not in the repository: a `NAME.md` that is neither a tracked
  path, nor a path relative to the citing file, nor the name of a tracked file, and any path
  into a `shared` folder outside the repository.

Prints every problem as FILE:LINE: message and exits 1 if there is one; run by CTest as
`no_conflict_markers` (and `no_conflict_markers_self_test`, which proves the checker
can fail)."""
import pathlib
import re
import subprocess
import sys

START = "<" * 7 + " "
MIDDLE = "=" * 7
END = ">" * 7 + " "
# A cited Markdown file: a run of path characters ending in .md (not part of a longer word).
CITED_MD = re.compile(r"(?<![A-Za-z0-9_./-])([A-Za-z0-9_./-]*[A-Za-z0-9_-]\.md)(?![A-Za-z0-9_])")
# A path out of the repository into a shared folder (../shared, /work/shared …).
OUTSIDE = re.compile(r"(?:\.\./)+" + "shared" + r"\b|/work/" + "shared" + r"\b")


def tracked_files(root: pathlib.Path) -> list:
    out = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], check=True,
                         capture_output=True).stdout
    return [p for p in out.decode("utf-8").split("\0") if p]


def read_text(path: pathlib.Path):
    """The file's text, or None for a binary file (a NUL byte or not UTF-8)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if b"\0" in data[:65536]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def check_markers(name: str, lines: list) -> list:
    problems = []
    inside = False
    for number, line in enumerate(lines, 1):
        if line.startswith(START):
            inside = True
            problems.append(f"{name}:{number}: merge-conflict marker (start)")
        elif line == MIDDLE and inside:
            problems.append(f"{name}:{number}: merge-conflict marker (middle)")
        elif line.startswith(END):
            inside = False
            problems.append(f"{name}:{number}: merge-conflict marker (end)")
    return problems


def check_citations(name: str, lines: list, tracked: set, basenames: set) -> list:
    problems = []
    folder = pathlib.PurePosixPath(name).parent
    for number, line in enumerate(lines, 1):
        for m in OUTSIDE.finditer(line):
            problems.append(f"{name}:{number}: cites \"{m.group(0)}\", which is outside the repository")
        for m in CITED_MD.finditer(line):
            cited = m.group(1)
            resolved = {_normalise(cited), _normalise(f"{folder}/{cited}")}
            if resolved & tracked or pathlib.PurePosixPath(cited).name in basenames:
                continue
            problems.append(f"{name}:{number}: cites \"{cited}\", which is not in the repository")
    return problems


def _normalise(path: str) -> str:
    parts = []
    for p in path.split("/"):
        if p in ("", "."):
            continue
        if p == ".." and parts:
            parts.pop()
        else:
            parts.append(p)
    return "/".join(parts)


def check(root: pathlib.Path) -> list:
    files = tracked_files(root)
    tracked = set(files)
    basenames = {pathlib.PurePosixPath(f).name for f in files}
    problems = []
    me = pathlib.Path(__file__).resolve()
    for name in files:
        if (root / name).resolve() == me:
            continue  # the checker names what it looks for
        text = read_text(root / name)
        if text is None:
            continue
        lines = text.splitlines()
        problems += check_markers(name, lines)
        problems += check_citations(name, lines, tracked, basenames)
    return problems


def self_test() -> int:
    """The checker must be able to fail: a tiny git tree with one conflict (three markers),
    one citation of a missing Markdown file, one path outside the repository, citations
    that resolve, a lone seven-'=' line outside any conflict and a binary file must give
    exactly those five problems."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        t = pathlib.Path(tmp)
        (t / "docs").mkdir()
        (t / "docs/a.md").write_text(f"intro\n{START}HEAD\nours\n{MIDDLE}\ntheirs\n{END}b\n"
                                     "See docs/b.md and b.md, and the rules in RULES.md.\n"
                                     f"Heading\n{MIDDLE}\n")
        (t / "docs/b.md").write_text("Our model is in ../" + "shared/spec.\n")
        (t / "blob.bin").write_bytes(b"\0" + START.encode() + b"x\n")
        subprocess.run(["git", "-C", str(t), "init", "-q"], check=True)
        subprocess.run(["git", "-C", str(t), "add", "."], check=True)
        found = check(t)
    expected = ["docs/a.md:2: merge-conflict marker (start)",
                "docs/a.md:4: merge-conflict marker (middle)",
                "docs/a.md:6: merge-conflict marker (end)",
                "docs/a.md:7: cites \"RULES.md\", which is not in the repository",
                "docs/b.md:1: cites \"../" + "shared\", which is outside the repository"]
    ok = found == expected
    print("check_text self-test:", "ok" if ok else f"FAILED: {found}")
    return 0 if ok else 1


def main() -> int:
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
    problems = check(root)
    for p in problems:
        print(p)
    print(f"check_text: {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
