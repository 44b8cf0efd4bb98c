#!/usr/bin/python3
"""Checks that every tool command in the given Markdown files (code-block lines starting with
build/bin/dlf-..., continuation lines joined, and inline `dlf-... --flag` commands) names a tool
that was built and only flags that the tool's --help lists, so that the documentation cannot
drift from the tools (a renamed or removed flag fails here). The commands are not run: they
point at the user's data.

  readme_commands.py BIN_DIR FILE.md...
  readme_commands.py --self_test BIN_DIR     (a made-up flag must be reported)
"""
import os
import re
import subprocess
import sys


def commands(path):
    lines = open(path, encoding="utf-8").read().split("\n")
    out, i = [], 0
    while i < len(lines):
        line = lines[i].strip()
        if line.startswith("build/bin/dlf-"):
            cmd = line
            while cmd.endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd = cmd[:-1] + " " + lines[i].strip()
            out.append((i + 1, cmd.split("#")[0][len("build/bin/"):]))
        else:
            for inline in re.findall(r"`(dlf-[a-z0-9-]+ [^`]*--[^`]*)`", lines[i]):
                out.append((i + 1, inline.replace("\\|", "|")))
        i += 1
    return out


def has_flag(help_text, name):
    """gflags lists "-name (help)"; argparse tools (dlf-adapt; help starting with "usage:")
    list "--name"."""
    if f"-{name} (" in help_text:
        return True
    return help_text.startswith("usage:") and re.search(
        rf"(?<![\w-])--{name}(?![\w-])", help_text) is not None


def self_test(bindir):
    import os
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        md = os.path.join(d, "t.md")
        with open(md, "w") as f:
            f.write("    build/bin/dlf-run --root R \\\n        --no_such_flag 1 --out O\n"
                    "and `dlf-batch --out O --noprogress`\n")
        r = subprocess.run([sys.executable, __file__, bindir, md], capture_output=True, text=True)
    ok = r.returncode == 1 and "dlf-run has no flag --no_such_flag" in r.stdout and \
        r.stdout.count("has no flag") == 1
    print(r.stdout, end="")
    print("readme_commands: self test", "passed" if ok else "FAILED")
    return 0 if ok else 1


def main():
    if sys.argv[1] == "--self_test":
        return self_test(sys.argv[2])
    bindir, files = sys.argv[1], sys.argv[2:]
    helps, failures, checked, skipped = {}, [], 0, set()
    found = [(f, n, c) for f in files for n, c in commands(f)]
    # Chained commands ("a && build/bin/b ...") are checked one by one.
    found = [(f, n, part.strip()[len("build/bin/"):] if part.strip().startswith("build/bin/")
              else part.strip()) for f, n, c in found for part in c.split("&&")]
    for path, line_no, cmd in found:
        if not cmd.startswith("dlf-"):
            continue
        tool = cmd.split()[0]
        if tool not in helps:
            try:
                r = subprocess.run([f"{bindir}/{tool}", "--help"], capture_output=True, text=True,
                                   timeout=60)
                helps[tool] = r.stdout + r.stderr
            except FileNotFoundError:
                helps[tool] = None
        if helps[tool] is None:
            # A dlf-* tool of apps/ must be built; a benchmark program may be switched off
            # (DLF_BUILD_BENCHMARKS=OFF, the sanitizer build): its commands are skipped.
            if os.path.exists(os.path.join("apps", tool + ".cc")):
                failures.append(f"{path}:{line_no}: {tool} is not built")
            else:
                skipped.add(tool)
            continue
        # Flags: --name, --name=value, --noname (gflags' negation of a bool); [optional] ones too.
        for flag in re.findall(r"(?<![\w-])--([a-z][a-z0-9_]*)", cmd):
            if flag in ("help", "version"):  # every tool's (apps/common ParseFlags)
                continue
            checked += 1
            name = flag
            if not has_flag(helps[tool], name) and name.startswith("no"):
                name = name[2:]
            if not has_flag(helps[tool], name):
                failures.append(f"{path}:{line_no}: {tool} has no flag --{flag}")
    for f in failures:
        print(f)
    if skipped:
        print("readme_commands: SKIPPED (not built here):", ", ".join(sorted(skipped)))
    print(f"readme_commands: {checked} flags in {len(helps)} tools checked, {len(failures)} problems")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
