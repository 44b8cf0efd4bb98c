#!/usr/bin/python3
"""Runs every command of the README's "Your own data" section, as written, on generated data.

    readme_own_data.py BIN_DIR PYTHON_MODULE_DIR README.md

The section's code blocks are read from the README itself: every shell command that starts
with build/bin/ (continuation lines joined; a comment `# or --a X instead of --b / --c` right
after a command runs it again with those flags swapped; other comments skipped) and the Python
example (the block that starts with `import deeplidarflow`; it runs as written). They run in a scratch folder that holds what
the commands name: a frame pair as files (a.png, b.png, a_lidar.png, b_lidar.png, a.bin,
b.bin), KITTI's two calibration files, a rig folder (my-drive/images, my-drive/scans) and a
KITTI raw drive. The only rewrites of a command are build/bin/ -> BIN_DIR and the raw drive's
/data/ -> the scratch folder's data/. my-rig.json is what the section's own dlf-rig command
writes (run first). The data: one frame pair of the synthetic test split at 320x96
(dlf-synth), its images repeated as a three-image drive. Each command must exit 0 and write
its --out folder (the Python example: run to its end). Fails when the section holds fewer
commands than it does today, so that a command cannot silently drop out of the test.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

# dlf-run pair (rasters, and scans as the comment beside it says), dlf-batch raw drive, dlf-run
# rig folder, dlf-rig
MIN_SHELL_COMMANDS = 5


def section(readme, title):
    text = open(readme, encoding="utf-8").read()
    start = text.index("\n## " + title + "\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def code_blocks(md):
    """Indented code blocks (after a blank line): lists of lines, common indent removed."""
    blocks, cur, prev_blank = [], None, True
    for line in md.split("\n"):
        indented = line.startswith("    ") and line.strip()
        if cur is not None:
            if indented or not line.strip():
                cur.append(line)
                continue
            blocks.append(cur)
            cur = None
        if indented and prev_blank:
            cur = [line]
        prev_blank = not line.strip()
    if cur is not None:
        blocks.append(cur)
    out = []
    for b in blocks:
        while b and not b[-1].strip():
            b.pop()
        indent = min(len(l) - len(l.lstrip()) for l in b if l.strip())
        out.append([l[indent:] for l in b])
    return out


VARIANT = re.compile(r"^# or ((?:--\S+ \S+ ?)+) instead of (--\S+(?: / --\S+)*)$")


def variant(cmd, comment):
    """The command with the flags a `# or --a X --b Y instead of --c / --d` comment swaps."""
    m = VARIANT.match(comment)
    if not m:
        return None
    for flag in m.group(2).split(" / "):
        cmd = re.sub(r" %s \S+" % re.escape(flag), "", cmd)
    cmd = re.sub(r"--out (\S+)", r"--out \1_variant", cmd)
    return cmd + " " + m.group(1).strip()


def shell_commands(block):
    cmds, cur = [], ""
    for line in block:
        s = line.strip()
        if s.startswith("#") and not cur and cmds and variant(cmds[-1], s):
            cmds.append(variant(cmds[-1], s))
            continue
        if not s or (s.startswith("#") and not cur):
            continue
        cur += (" " if cur else "") + s.rstrip("\\").strip()
        if not s.endswith("\\"):
            if cur.startswith("build/bin/"):
                cmds.append(cur)
            cur = ""
    return cmds


def run(cmd, cwd, env=None):
    print("+ " + cmd, flush=True)
    p = subprocess.run(cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        print(p.stdout[-4000:], p.stderr[-4000:], sep="\n")
        raise SystemExit("FAILED (exit %d): %s" % (p.returncode, cmd))
    return p


def make_data(bin_dir, work):
    ds = os.path.join(work, "dataset")
    run(f"{bin_dir}/dlf-synth --out {ds} --split test --count 1 --width 320 --height 96 "
        "--lidar_points 1500 --quiet", work)
    cp = lambda src, dst: (os.makedirs(os.path.dirname(os.path.join(work, dst)) or work,
                                       exist_ok=True),
                           shutil.copyfile(os.path.join(ds, src), os.path.join(work, dst)))
    cp("image_2/000000_10.png", "a.png")
    cp("image_2/000000_11.png", "b.png")
    cp("lidar_0/000000_10.png", "a_lidar.png")
    cp("lidar_1/000000_10.png", "b_lidar.png")
    cp("velodyne/000000_10.bin", "a.bin")
    cp("velodyne/000000_11.bin", "b.bin")
    cp("calib_cam_to_cam/000000.txt", "calib_cam_to_cam.txt")
    cp("calib_velo_to_cam/000000.txt", "calib_velo_to_cam.txt")
    for k, t in enumerate(["10", "11"]):
        cp(f"image_2/000000_{t}.png", f"my-drive/images/00001{k}.png")
        cp(f"velodyne/000000_{t}.bin", f"my-drive/scans/00001{k}.bin")
    # KITTI raw layout: DATE/calib_*.txt, DATE/DATE_drive_NNNN_sync/{image_02,velodyne_points}.
    date = "data/2011_09_26"
    drive = date + "/2011_09_26_drive_0005_sync"
    cp("calib_cam_to_cam/000000.txt", date + "/calib_cam_to_cam.txt")
    cp("calib_velo_to_cam/000000.txt", date + "/calib_velo_to_cam.txt")
    for k, t in enumerate(["10", "11", "10"]):
        cp(f"image_2/000000_{t}.png", f"{drive}/image_02/data/{k:010d}.png")
        cp(f"velodyne/000000_{t}.bin", f"{drive}/velodyne_points/data/{k:010d}.bin")


def main():
    bin_dir, py_dir, readme = (os.path.abspath(a) for a in sys.argv[1:4])
    md = section(readme, "Your own data")
    blocks = code_blocks(md)
    shell = [c for b in blocks for c in shell_commands(b)]
    python = [b for b in blocks if b and b[0].startswith("import deeplidarflow")]
    if len(shell) < MIN_SHELL_COMMANDS or len(python) != 1:
        raise SystemExit("FAILED: the section has %d shell commands (expected >= %d) and %d "
                         "Python examples (expected 1)" % (len(shell), MIN_SHELL_COMMANDS,
                                                           len(python)))
    work = tempfile.mkdtemp(prefix="readme_own_data_")
    make_data(bin_dir, work)

    def rewrite(cmd):
        return re.sub(r"(?<![\w/.])/data/", os.path.join(work, "data") + "/",
                      cmd.replace("build/bin/", bin_dir + "/", 1))

    # dlf-rig writes the rig file the rig-folder command reads.
    shell.sort(key=lambda c: not c.startswith("build/bin/dlf-rig "))
    for cmd in shell:
        run(rewrite(cmd), work)
        out = re.search(r"--out (\S+)", cmd)
        target = os.path.join(work, out.group(1)) if out else None
        if target and not (os.path.isfile(target) or
                           (os.path.isdir(target) and os.listdir(target))):
            raise SystemExit("FAILED: %s wrote nothing to %s" % (cmd, out.group(1)))
    script = rewrite("\n".join(python[0])) + "\nprint('python example: done')\n"
    with open(os.path.join(work, "example.py"), "w") as f:
        f.write(script)
    env = dict(os.environ, PYTHONPATH=py_dir + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = run(f"{sys.executable} example.py", work, env)
    if "python example: done" not in p.stdout:
        raise SystemExit("FAILED: the Python example did not run to its end")
    print("readme_own_data: %d commands and the Python example ran" % len(shell))
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
