"""Which normal smoothing window k gives stable normals on pixel boundaries?

docs/design.md: the inward normal at point i is the left normal of x[i+k] - x[i-k]; pixel
boundaries need k > 1. This script measures, for k = 1..8, the angular error of
``Boundary.from_points(points, window=k).normals`` on real pixel contours:

* discs of radius 10..50 px at random sub-pixel centres (true normal: towards the centre);
* the paper's synthetic polygons (``synthetic_suite(0)``, every 5th shape), filled into an
  image at 1 px = 1 mm with ``cv2.fillPoly`` (sub-pixel vertices, ``shift=8``); true normal:
  the inward normal of the nearest true side, leaving out points within k px of a vertex
  (as asked) and, for a like-for-like comparison across k, within 8 px of a vertex;

each contour from ``cv2.findContours(..., CHAIN_APPROX_NONE)`` with y flipped
(y_mm = H - 1 - row). It also measures the frame-to-frame jitter: every object is moved
by a sub-pixel step (0.37, 0.23) px per frame over 4 frames (a slowly moving object under
the camera); points of consecutive frames are matched (nearest point after undoing the
known shift, < 0.75 px), and the jitter is the angle between their normals (the true
normals are equal, so it is pure raster noise). Finally the corner cost of a wide window:
the fraction of all polygon points (none left out) whose normal is more than 15 degrees off.

Run: ``python experiments/normals_window.py`` (about a minute on 2 CPU cores); writes
``results/normals_window.json`` and prints a table.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import print_table, write_json  # noqa: E402

from jaxgrasp.boundary import DEFAULT_WINDOW, Boundary  # noqa: E402
from jaxgrasp.shapes import synthetic_suite  # noqa: E402

WINDOWS = list(range(1, 9))
RADII = [10, 15, 20, 25, 30, 40, 50]
STEP = np.array([0.37, 0.23])  # px per frame
FRAMES = 4
SHIFT = 8  # cv2 fixed-point bits for sub-pixel vertices
MATCH_PX = 0.75
CORNER_EXCLUDE_FIXED = 8.0


# ---------------------------------------------------------------------- rasterising
def contour_mm(mask: np.ndarray) -> np.ndarray:
    """The outer contour of a binary image as (N, 2) points in mm (x = col, y = H-1-row)."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=len)[:, 0, :].astype(np.float64)  # (col, row)
    return np.stack([c[:, 0], mask.shape[0] - 1 - c[:, 1]], axis=1)


def disc_mask(centre, radius, size) -> np.ndarray:
    """Pixels whose centre lies inside the disc (exact, no drawing quirks)."""
    rows, cols = np.mgrid[0:size, 0:size]
    x, y = cols, size - 1 - rows
    return (((x - centre[0]) ** 2 + (y - centre[1]) ** 2) <= radius**2).astype(np.uint8)


def polygon_mask(vertices_mm, size) -> np.ndarray:
    v = np.asarray(vertices_mm, np.float64)
    img_pts = np.stack([v[:, 0], size - 1 - v[:, 1]], axis=1)  # (col, row)
    fixed = np.round(img_pts * (1 << SHIFT)).astype(np.int32)
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [fixed], 1, lineType=cv2.LINE_8, shift=SHIFT)
    return mask


# ---------------------------------------------------------------------- true normals
def angle_between(a, b) -> np.ndarray:
    """Unsigned angle (degrees) between unit vectors a and b (..., 2)."""
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.abs(np.arctan2(cross, dot)))


def polygon_truth(points, vertices):
    """Per point: the inward normal of the nearest side, and the distance to the nearest vertex."""
    v = np.asarray(vertices, np.float64)
    if np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]) < 0:
        v = v[::-1]
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    t = np.einsum("nsk,sk->ns", points[:, None, :] - a[None], ab) / np.einsum("sk,sk->s", ab, ab)
    q = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    side = np.argmin(np.linalg.norm(points[:, None, :] - q, axis=2), axis=1)
    d = ab[side] / np.linalg.norm(ab[side], axis=1, keepdims=True)
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1)  # left normal of a CCW side = inward
    vdist = np.min(np.linalg.norm(points[:, None, :] - v[None], axis=2), axis=1)
    return normal, vdist


# ---------------------------------------------------------------------- matching frames
def jitter(frame_a, frame_b, shift_ab, keep_a=None) -> np.ndarray:
    """Angles between normals of matched points of two frames (b = a moved by shift_ab)."""
    pa, na = frame_a
    pb, nb = frame_b
    pb = pb - shift_ab
    if keep_a is not None:
        pa, na = pa[keep_a], na[keep_a]
    d = np.linalg.norm(pa[:, None, :] - pb[None], axis=2)
    j = np.argmin(d, axis=1)
    ok = d[np.arange(len(pa)), j] < MATCH_PX
    return angle_between(na[ok], nb[j[ok]])


def normals_for(points, k):
    b = Boundary.from_points(points, window=k)
    n = int(b.count)
    return np.asarray(b.points, np.float64)[:n], np.asarray(b.normals, np.float64)[:n]


# ---------------------------------------------------------------------- the runs
def run_discs(rng):
    err = {k: [] for k in WINDOWS}
    jit = {k: [] for k in WINDOWS}
    per_radius = {k: {r: [] for r in RADII} for k in WINDOWS}
    for r in RADII:
        for _rep in range(3):
            size = 2 * r + 20
            c0 = np.array([size / 2, size / 2]) + rng.uniform(-0.5, 0.5, 2)
            contours = [contour_mm(disc_mask(c0 + f * STEP, r, size)) for f in range(FRAMES)]
            for k in WINDOWS:
                frames = []
                for f, pts in enumerate(contours):
                    p, a = normals_for(pts, k)
                    c = c0 + f * STEP
                    true = (c - p) / np.linalg.norm(c - p, axis=1, keepdims=True)
                    e = angle_between(a, true)
                    err[k].append(e)
                    per_radius[k][r].append(e)
                    frames.append((p, a))
                for f in range(FRAMES - 1):
                    jit[k].append(jitter(frames[f], frames[f + 1], STEP))
    return err, jit, per_radius


def run_polygons(rng):
    suite = synthetic_suite(0)
    verts = [v for seq in suite.vertices for v in seq][::5]
    size = 140
    err = {k: [] for k in WINDOWS}  # excluding points within k px of a vertex
    err_fixed = {k: [] for k in WINDOWS}  # excluding points within 8 px of a vertex
    bad_all = {k: [] for k in WINDOWS}  # all points: error > 15 degrees
    err_all = {k: [] for k in WINDOWS}  # all points, corners included
    jit = {k: [] for k in WINDOWS}
    for v in verts:
        v = v + (size - 120) / 2 + rng.uniform(-0.5, 0.5, 2)
        contours = [contour_mm(polygon_mask(v + f * STEP, size)) for f in range(FRAMES)]
        for k in WINDOWS:
            frames = []
            for f, pts in enumerate(contours):
                p, a = normals_for(pts, k)
                true, vdist = polygon_truth(p, v + f * STEP)
                e = angle_between(a, true)
                err[k].append(e[vdist > k])
                err_fixed[k].append(e[vdist > CORNER_EXCLUDE_FIXED])
                bad_all[k].append(e > 15.0)
                err_all[k].append(e)
                frames.append((p, a, vdist))
            for f in range(FRAMES - 1):
                keep = frames[f][2] > CORNER_EXCLUDE_FIXED
                jit[k].append(jitter(frames[f][:2], frames[f + 1][:2], STEP, keep))
    return err, err_fixed, bad_all, err_all, jit, len(verts)


def stats(chunks):
    x = np.concatenate(chunks)
    return float(np.median(x)), float(np.percentile(x, 95)), int(len(x))


def main():
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    d_err, d_jit, d_rad = run_discs(rng)
    p_err, p_err8, p_bad, p_all, p_jit, n_poly = run_polygons(rng)
    rows = []
    for k in WINDOWS:
        dm, d95, dn = stats(d_err[k])
        jm, j95, _ = stats(d_jit[k])
        pm, p95, pn = stats(p_err[k])
        pm8, p958, _ = stats(p_err8[k])
        pjm, pj95, _ = stats(p_jit[k])
        bad = float(np.mean(np.concatenate(p_bad[k])))
        am, a95, _ = stats(p_all[k])
        amean = float(np.mean(np.concatenate(p_all[k])))
        rows.append({
            "k": k,
            "disc_med": dm, "disc_p95": d95, "disc_jit_med": jm, "disc_jit_p95": j95,
            "poly_med": pm, "poly_p95": p95, "poly8_med": pm8, "poly8_p95": p958,
            "poly_jit_med": pjm, "poly_jit_p95": pj95, "poly_bad15": bad,
            "all_med": am, "all_p95": a95, "all_mean": amean,
            "disc_points": dn, "poly_points": pn,
        })
    radius_rows = []
    for r in RADII:
        row = {"radius": r}
        for k in WINDOWS:
            row[f"p95_k{k}"] = float(np.percentile(np.concatenate(d_rad[k][r]), 95))
        radius_rows.append(row)
    cols = ["k", "disc_med", "disc_p95", "disc_jit_med", "disc_jit_p95", "poly_med", "poly_p95",
            "poly8_med", "poly8_p95", "poly_jit_med", "poly_jit_p95", "poly_bad15", "all_mean", "all_p95"]
    print("angular error of the normals (degrees); jitter = frame-to-frame change at matched points")
    print("poly: excluding points within k px of a vertex; poly8: within 8 px (same points for all k);")
    print("poly_bad15: fraction of ALL polygon points (corners included) more than 15 degrees off\n")
    print_table(rows, cols)
    print("\ndisc 95th percentile error by radius (degrees)")
    print_table(radius_rows)

    # The recommendation. Away from corners the error falls with every step of k (the
    # chord averages more pixel steps); near a corner a window of k smears the normal over
    # k px on both sides. The mean error over ALL polygon points weighs both: pick its
    # minimum; also report the best window for smooth boundaries (discs).
    by_k = {r["k"]: r for r in rows}
    pick = min(WINDOWS, key=lambda k: by_k[k]["all_mean"])
    best_disc = min(r["disc_p95"] for r in rows)
    smooth = next(r["k"] for r in rows if r["disc_p95"] <= 1.1 * best_disc)
    d, c = by_k[DEFAULT_WINDOW], by_k[pick]
    neighbours = ", ".join(f"{by_k[k]['all_mean']:.2f} at k = {k}" for k in (pick - 1, pick + 1) if k in by_k)
    verdict = (
        f"pick k = {pick}: the lowest mean normal error over all polygon points, corners "
        f"included ({c['all_mean']:.2f} deg; {neighbours}), with a p95 of {c['poly_p95']:.2f} deg "
        f"on the sides, {c['disc_p95']:.2f} deg on discs and a frame-to-frame jitter p95 of "
        f"{c['poly_jit_p95']:.2f} deg. Larger windows keep improving smooth parts (disc p95 "
        f"within 10% of the best, {best_disc:.2f} deg, from k = {smooth}) but smear every "
        f"corner ({by_k[smooth]['poly_bad15']:.1%} of polygon points > 15 deg off at k = {smooth} "
        f"vs {c['poly_bad15']:.1%} at k = {pick}); k = 1 is unusable ({by_k[1]['disc_p95']:.1f} deg p95). "
        f"DEFAULT_WINDOW = {DEFAULT_WINDOW}: "
        + ("the data supports it for polygonal objects like the paper's; smooth blobs would "
           f"prefer k = {smooth}." if pick == DEFAULT_WINDOW else
           f"the data does not support it (mean error {d['all_mean']:.2f} deg vs {c['all_mean']:.2f}).")
    )
    print("\n" + verdict)
    path = write_json("normals_window.json", {
        "windows": WINDOWS, "radii": RADII, "polygons": n_poly, "frames": FRAMES,
        "step_px": STEP.tolist(), "rows": rows, "disc_p95_by_radius": radius_rows,
        "pick": pick, "pick_smooth": smooth, "default_window": DEFAULT_WINDOW, "verdict": verdict,
        "seconds": time.perf_counter() - t0,
    })
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
