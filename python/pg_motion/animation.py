"""Clips as matplotlib animations, for notebooks and reports: a clip, or a query beside its answers,
as 3D stick figures playing in step.

    import psycopg, pg_motion
    conn = psycopg.connect()
    anim = pg_motion.animate_answers(conn, "motions", 42, k=3)   # the query and its top 3
    anim.save("answers.gif")            # or, in Jupyter: from IPython.display import HTML;
                                        # HTML(anim.to_jshtml())
    pg_motion.animate([joints], fps=30, skeleton=pg_motion.skeleton(conn), out="clip.gif")

Needs matplotlib (and Pillow to write GIFs; MP4 needs ffmpeg): `pip install 'pg_motion[animate]'`.
"""

import textwrap
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np
from psycopg import sql

from .adapters import FLOAT4_ARRAY_OID, JointsLoader, extension_schema

# Frames a second the animation shows at most: a GIF's frame delay is in hundredths of a second,
# and 25 keeps a 4 s clip under 2 MB.
MAX_FPS = 25.0
SIMILAR, DISSIMILAR, BONE = "#1f9d55", "#d64545", "#3b4a5a"


@dataclass(frozen=True)
class Skeleton:
    """The canonical joints and their bones, as the server states them (motion_joint_names(),
    motion_joint_parents())."""

    names: Sequence[str]
    parents: Sequence[int]  # -1 for the root


def skeleton(conn) -> Skeleton:
    """The skeleton of the extension in `conn`'s database."""
    ext = sql.Identifier(extension_schema(conn))
    names, parents = conn.execute(
        sql.SQL("SELECT {e}.motion_joint_names(), {e}.motion_joint_parents()").format(e=ext)).fetchone()
    return Skeleton(tuple(names), tuple(-1 if p is None else names.index(p) for p in parents))


def animate(clips, fps, skeleton: Skeleton, titles: Optional[List[str]] = None, marks=None,
            out: Optional[str] = None, columns: int = 4, size: float = 3.0):
    """A matplotlib FuncAnimation of `clips` (arrays of frames x 17 x 3, Y up) side by side, each
    over its own duration in step with the first (as the viewer plays them). `fps` is one rate
    or one per clip; `marks` per clip maps joint names to "similar" or "dissimilar" (the joints a
    tree compared, as motion_explain gives them). With `out` (a .gif or .mp4 path) it is also
    saved there."""
    import matplotlib

    if out is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    clips = [np.asarray(c, np.float32).reshape(len(c), -1, 3) for c in clips]
    if not clips or any(c.shape[0] == 0 for c in clips):
        raise ValueError("every clip needs at least one frame")
    rates = list(fps) if np.ndim(fps) else [float(fps)] * len(clips)
    titles = titles or [""] * len(clips)
    marks = marks or [{}] * len(clips)
    duration = clips[0].shape[0] / rates[0]
    shown = max(2, int(round(duration * min(MAX_FPS, rates[0]))))
    cols = min(columns, len(clips))
    rows = (len(clips) + cols - 1) // cols
    fig = plt.figure(figsize=(size * cols, size * rows))
    artists = []
    for i, clip in enumerate(clips):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        # Matplotlib's vertical is z: draw (x, z, y). Scaled to its own height, root followed.
        height = np.ptp(clip[0, :, 1]) or 1.0
        ax.set_xlim(-0.45 * height, 0.45 * height)
        ax.set_ylim(-0.45 * height, 0.45 * height)
        ax.set_zlim(0, 0.9 * height)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=15, azim=-60)
        ax.set_axis_off()
        ax.set_title(textwrap.shorten(titles[i].split("\n")[0], 40) + "\n" + textwrap.shorten(
            "".join(titles[i].split("\n")[1:2]), 40), fontsize=8)
        floor = clip[:, :, 1].min()
        lines = []
        for j, p in enumerate(skeleton.parents):
            if p >= 0:
                (line,) = ax.plot([], [], [], color=BONE, lw=2)
                lines.append((j, p, line))
        colours = [SIMILAR if marks[i].get(n) == "similar" else DISSIMILAR if marks[i].get(n) == "dissimilar" else BONE
                   for n in skeleton.names]
        dots = ax.scatter(np.zeros(len(skeleton.names)), np.zeros(len(skeleton.names)), np.zeros(len(skeleton.names)),
                          c=colours, s=[40 if n in marks[i] else 10 for n in skeleton.names], depthshade=False)
        artists.append((clip, floor, lines, dots))

    def draw(step):
        phase = step / (shown - 1)
        changed = []
        for clip, floor, lines, dots in artists:
            f = int(round(phase * (clip.shape[0] - 1)))
            pose = clip[f] - np.array([clip[f, 0, 0], floor, clip[f, 0, 2]], np.float32)
            for j, p, line in lines:
                line.set_data_3d([pose[p, 0], pose[j, 0]], [pose[p, 2], pose[j, 2]], [pose[p, 1], pose[j, 1]])
                changed.append(line)
            dots._offsets3d = (pose[:, 0], pose[:, 2], pose[:, 1])
            changed.append(dots)
        return changed

    anim = FuncAnimation(fig, draw, frames=shown, interval=1000.0 * duration / shown, blit=False)
    if out is not None:
        if str(out).lower().endswith(".gif"):
            from matplotlib.animation import PillowWriter

            anim.save(out, writer=PillowWriter(fps=shown / duration))
        else:
            anim.save(out, fps=shown / duration)
        plt.close(fig)
    return anim


def animate_answers(conn, table, key, k=4, out=None, **options):
    """The clip `key` of `table` (a table of clips as the viewer shows them: an integer key, a
    motion_features column, real[] joints and fps) beside its top `k` by `<~>`, the joints the
    tree compared marked on each answer."""
    from .viewer import catalog

    schema, features_type, _ = catalog.extension_objects(conn)
    lib = catalog.library(conn, table, features_type)
    ext = sql.Identifier(schema)
    cur = conn.cursor(binary=True)
    cur.adapters.register_loader(FLOAT4_ARRAY_OID, JointsLoader)
    ident = sql.Identifier
    title = ident(lib.title) if lib.title else sql.SQL("NULL::pg_catalog.text")
    rows = cur.execute(
        sql.SQL("WITH q AS (SELECT {f} AS f FROM {t} WHERE {k} OPERATOR(pg_catalog.=) %s)"
                " (SELECT 0 AS rank, {title}, {fps}::pg_catalog.float8, {j}, NULL::pg_catalog.jsonb"
                "  FROM {t} WHERE {k} OPERATOR(pg_catalog.=) %s)"
                " UNION ALL"
                " (SELECT pg_catalog.row_number() OVER (ORDER BY a.score), a.title, a.fps, a.j,"
                "  {ext}.motion_explain(q.f, a.f) FROM q,"
                "  LATERAL (SELECT {title} AS title, {fps}::pg_catalog.float8 AS fps, {j} AS j, {f} AS f,"
                "   {f} OPERATOR({ext}.<~>) q.f AS score FROM {t}"
                "   WHERE {k} OPERATOR(pg_catalog.<>) %s ORDER BY {f} OPERATOR({ext}.<~>) q.f LIMIT %s) a)"
                " ORDER BY rank").format(
            f=ident(lib.features), t=lib.ident, k=ident(lib.key), title=title, fps=ident(lib.fps),
            j=ident(lib.joints), ext=ext),
        (key, key, key, k)).fetchall()
    if not rows or rows[0][0] != 0:
        raise LookupError(f"table {lib.display} has no clip {key}")
    skel = skeleton(conn)
    marks = [{}] + [{n["joint"]: n["branch"] for n in e["nodes"]} for *_, e in rows[1:]]
    titles = [f"query\n{rows[0][1] or key}"] + [
        f"{r}. score {e['score']:.3f}\n{t or ''}" for r, t, _, _, e in rows[1:]]
    return animate([r[3] for r in rows], [r[2] for r in rows], skel, titles, marks, out=out, **options)
