#!/usr/bin/env python3
"""Cutting long takes into windows: motion_segments' frames a second on one backend, this build
against a past release built from its commit, side by side in one run, and whether both store
the same values.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/cutting.py [--release 0.6.0=a8f7ff0] [--rounds 5] [--out cutting]

The release is built by tools/package_commit.sh (cached where the upgrade test caches it) and
loaded under its own library name, `pg_motion_<version>.so`, into a database of its own,
`pg_motion_bench_cutting` (a version-specific control file points that version at that library
while the extension is created, and is removed right after): each backend has one library. So
this needs write access to the server's library and extension folders, as the upgrade test does.

The takes are every clip of the `motions` table (tools/run.sh loads them, 30 fps), joined 20 to a
take, each take one performer's clips, as bench/takes.py joins them (about four hours at 30 fps),
in a table of each database. Each round times `SELECT count(*) FROM takes t,
motion_segments(t.joints, t.fps)` on each database, one right after the other, which one first
alternating from round to round (one warm-up first): the speed-up is the median over the rounds
of each round's ratio, so that a slower or faster spell of the machine (it shares its cores)
moves both builds of a round alike. Then every window of the first takes is compared: the
release's values, copied over in binary, against this build's, by their text form.
Writes bench/results/<out>.json and <out>.md.
"""

import argparse
import json
import os
import pathlib
import random
import statistics
import subprocess
import time

import psycopg

from takes import FPS, PERFORMER, connect, performers_takes
from pg_motion import register
from pg_motion.takes import join_clips

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATABASE = "pg_motion_bench_cutting"
CACHE = pathlib.Path(os.environ.get("PGM_RELEASE_CACHE", pathlib.Path(os.environ.get(
    "XDG_CACHE_HOME", pathlib.Path.home() / ".cache")) / "pg_motion" / "releases"))
# Takes whose every window is compared between the two builds (some 40,000 windows).
COMPARED_TAKES = 20
CUT = "SELECT count(*) FROM bench_cut_takes t, motion_segments(t.joints, t.fps)"


def pg_config(flag):
    out = subprocess.run([os.environ.get("PG_CONFIG", "pg_config"), flag], check=True, capture_output=True, text=True)
    return pathlib.Path(out.stdout.strip())


def install_release(version, commit):
    """Builds the release and creates it in DATABASE, bound to its own library file."""
    out = CACHE / commit
    subprocess.run(["bash", str(ROOT / "tools" / "package_commit.sh"), commit, str(out)], check=True)
    libdir, extdir = pg_config("--pkglibdir"), pg_config("--sharedir") / "extension"
    library = f"pg_motion_{version.replace('.', '_')}"
    (libdir / f"{library}.so").write_bytes((out / "lib" / "pg_motion.so").read_bytes())
    script = extdir / f"pg_motion--{version}.sql"
    control = extdir / f"pg_motion--{version}.control"
    had_script = script.exists()
    with psycopg.connect(dbname="postgres", autocommit=True) as c:
        c.execute(f"DROP DATABASE IF EXISTS {DATABASE}")
        c.execute(f"CREATE DATABASE {DATABASE}")
    try:
        if not had_script:
            script.write_bytes((out / "extension" / script.name).read_bytes())
        control.write_text(f"module_pathname = '$libdir/{library}'\n")
        with psycopg.connect(dbname=DATABASE, autocommit=True) as c:
            c.execute(f"CREATE EXTENSION pg_motion VERSION '{version}'")
    finally:
        control.unlink(missing_ok=True)
        if not had_script:
            script.unlink(missing_ok=True)


def fill(conns, names):
    """The takes, the same in each database; returns (takes, frames)."""
    src = conns[0]
    rows = [dict(zip(("id", "label", "group", "joints"), r)) for r in src.execute(
        f"SELECT id, label, {PERFORMER}, joints FROM motions ORDER BY id", binary=True)]
    if not rows:
        raise SystemExit("the motions table is empty: run tools/run.sh first")
    takes = [join_clips([r["joints"] for r in take], names)[0]
             for take in performers_takes(rows, random.Random(7))]
    for c in conns:
        c.execute("DROP TABLE IF EXISTS bench_cut_takes, bench_cut_windows")
        c.execute("CREATE TABLE bench_cut_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
        c.execute("ALTER TABLE bench_cut_takes ALTER COLUMN joints SET STORAGE EXTERNAL")
        with c.cursor() as cur:
            for i, joints in enumerate(takes):
                cur.execute("INSERT INTO bench_cut_takes VALUES (%s, %s, %b)", (i, FPS, joints))
        c.execute("VACUUM ANALYZE bench_cut_takes")
    return len(takes), sum(len(t) for t in takes)


def same_values(release, current):
    """Windows of the first takes whose values differ between the builds, and how many were compared."""
    window_table = ("CREATE TABLE bench_cut_windows AS SELECT t.id AS take_id, s.start_frame, s.end_frame, s.features"
                    " FROM bench_cut_takes t, motion_segments(t.joints, t.fps) s WHERE t.id < %s" % COMPARED_TAKES)
    release.execute(window_table)
    current.execute("CREATE TABLE bench_cut_windows (take_id bigint, start_frame int, end_frame int, features motion_features)")
    with release.cursor().copy("COPY bench_cut_windows TO STDOUT (FORMAT binary)") as out, \
            current.cursor().copy("COPY bench_cut_windows FROM STDIN (FORMAT binary)") as into:
        for block in out:
            into.write(block)
    compared, differing = current.execute(
        "SELECT count(*), count(*) FILTER (WHERE n.features IS NULL OR o.features::text <> n.features::text)"
        " FROM bench_cut_windows o LEFT JOIN (SELECT t.id AS take_id, s.* FROM bench_cut_takes t,"
        " motion_segments(t.joints, t.fps) s WHERE t.id < %s) n USING (take_id, start_frame, end_frame)",
        (COMPARED_TAKES,)).fetchone()
    extra = current.execute("SELECT count(*) FROM bench_cut_takes t, motion_segments(t.joints, t.fps) s"
                            " WHERE t.id < %s", (COMPARED_TAKES,)).fetchone()[0] - compared
    for c in (release, current):
        c.execute("DROP TABLE bench_cut_windows")
    return compared, differing, extra


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--release", default="0.6.0=a8f7ff0", help="VERSION=COMMIT of the past release")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", default="cutting")
    args = ap.parse_args()
    version, commit = args.release.split("=")
    install_release(version, commit)
    current = connect()
    release = psycopg.connect(dbname=DATABASE, autocommit=True)
    register(release, arrays=True)
    names = current.execute("SELECT motion_joint_names()").fetchone()[0]
    takes, frames = fill([current, release], names)
    print(f"{takes} takes, {frames:,} frames ({frames / FPS / 3600:.2f} h at 30 fps)", flush=True)
    windows = current.execute(CUT).fetchone()[0]
    assert release.execute(CUT).fetchone()[0] == windows, "the builds cut the takes into different windows"
    seconds = {"release": [], "current": []}
    for r in range(args.rounds):
        order = (("release", release), ("current", current))
        for name, c in order if r % 2 == 0 else order[::-1]:
            started = time.perf_counter()
            c.execute(CUT)
            seconds[name].append(time.perf_counter() - started)
        print(f"round {r + 1}: {version} {frames / seconds['release'][-1]:,.0f} frames/s,"
              f" this build {frames / seconds['current'][-1]:,.0f} frames/s", flush=True)
    compared, differing, extra = same_values(release, current)
    for c in (release, current):
        c.execute("DROP TABLE bench_cut_takes")
    release.close()
    with psycopg.connect(dbname="postgres", autocommit=True) as c:
        c.execute(f"DROP DATABASE {DATABASE}")
    rate = {k: frames / statistics.median(v) for k, v in seconds.items()}
    result = {
        "release": version, "commit": commit, "takes": takes, "frames": frames, "windows": windows,
        "rounds": args.rounds, "seconds": seconds,
        "release_frames_per_second": rate["release"], "current_frames_per_second": rate["current"],
        "speedup": statistics.median(a / b for a, b in zip(seconds["release"], seconds["current"])),
        "windows_compared": compared, "windows_differing": differing, "windows_only_in_current": extra,
    }
    out = ROOT / "bench" / "results"
    (out / f"{args.out}.json").write_text(json.dumps(result, indent=1) + "\n")
    md = f"""# Cutting long takes, this build against {version} (`bench/cutting.py --release {args.release} --rounds {args.rounds}`)

{takes} takes, {frames:,} frames ({frames / FPS / 3600:.2f} h at 30 fps), {windows:,} windows at the default ladder;
one backend each, the builds one after the other in each of {args.rounds} rounds (medians below).

| build | frames/s | seconds a round |
|---|---|---|
| {version} ({commit}) | {rate['release']:,.0f} | {statistics.median(seconds['release']):.2f} |
| this build | {rate['current']:,.0f} | {statistics.median(seconds['current']):.2f} |

Each round's ratio: {', '.join(f'{a / b:.2f}' for a, b in zip(seconds['release'], seconds['current']))}.
This build cuts {result['speedup']:.2f} times as fast (the median ratio). Values: {compared:,} windows of the first
{COMPARED_TAKES} takes compared by their text form, {differing} differ, {extra} only in this build.
"""
    (out / f"{args.out}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
