"""``jaxgrasp demo``: render a deforming object, track it, print a table, draw a figure.

The demo is what ``make demo`` runs: it renders 100x100 grey frames of a slowly deforming
dark blob (``render``), writes them as ``deforming_blob.mp4``, tracks that video with the pipeline
of ``jaxgrasp track`` (``pipeline``), prints a row per frame, and draws six of the frames
with their grasps as a paper-style panel (``figure.png``; needs matplotlib).
"""
from __future__ import annotations

import time
import warnings
from pathlib import Path

from .annotate import write_video
from .configs import LoadedConfig
from .pipeline import PipelineWarning, TrackOptions, run_tracking
from .pipeline.tracker import COMPILE_HINT
from .render import render_demo_frames
from .vision import resolve_inputs

__all__ = ["FPS", "VIDEO_STEM", "run_demo"]

#: The rendered input video's name; its results go into the folder of that name.
VIDEO_STEM = "deforming_blob"
#: The frame rate of the rendered input video.
FPS = 30.0
_PANELS = 6


class _Table:
    """The per-frame table on stdout, and the grasps of the frames the figure shows."""

    HEADER = (f"{'frame':>5}  {'contacts (column, row) px':<34} {'objective':>10} {'epsilon':>8} {'closure':>8} "
              f"{'gens':>5} {'ms':>7}")

    def __init__(self, picks: set[int]):
        self.picks = picks
        self.kept: dict[int, tuple] = {}

    def print_header(self) -> None:
        print(self.HEADER)
        print("-" * len(self.HEADER))

    def row(self, record: dict, fb) -> None:
        """Print one record (``pipeline.run_tracking``'s ``on_record``)."""
        if record["status"] != "failed":  # ok or infeasible: the grasp, its closure says which
            contacts = " ".join(f"({x:.0f},{y:.0f})" for x, y in record["contacts_px"])
            closure = ("form" if record["form_closure"] else "none") if record["status"] == "ok" else "infeas."
            print(f"{record['frame']:>5}  {contacts:<34} {record['objective']:>10.1f} {record['epsilon']:>8.4f} "
                  f"{closure:>8} {record['generations']:>5} {1e3 * record['seconds']:>7.2f}", flush=True)
        else:
            print(f"{record['frame']:>5}  failed: {record['reason']}", flush=True)
        if record["frame"] in self.picks and fb is not None and fb.ok:
            self.kept[record["frame"]] = (fb.boundary, record)


def _figure(kept: dict[int, tuple], path: Path) -> Path | None:
    """The paper-style panel of the kept frames; None (with a warning) without matplotlib."""
    try:
        from . import plot

        frames = sorted(kept)
        plot.plot_sequence([kept[f][0] for f in frames], [kept[f][1] for f in frames],
                           titles=[f"({'abcdef'[i]}) frame {f}" for i, f in enumerate(frames)],
                           suptitle="jaxgrasp demo: four-finger form-closure grasps of a deforming object",
                           path=path)
    except ImportError as err:
        warnings.warn(f"{err}; skipped figure.png", PipelineWarning, stacklevel=2)
        return None
    return path


def run_demo(out_dir, config: LoadedConfig, *, frames: int = 90, chunk: int | None = None, seed: int = 0) -> dict:
    """Render, track and report the demo.

    Args:
      out_dir: the output folder (created): deforming_blob.mp4, the outputs of ``jaxgrasp track``
        in ``deforming_blob/``
        and figure.png; an earlier demo's results there are replaced.
      config: the GA and tracking policy (``configs.load_config``).
      frames: the frames to render.
      chunk: frames per compiled call (default all frames: one compilation).
      seed: the shape, noise and GA seed.

    Returns:
      The run's summary (``pipeline.run_tracking``).

    Raises:
      ValueError: ``frames`` < 1. OSError: the output folder cannot be written.
    """
    t0 = time.perf_counter()
    if frames < 1:
        raise ValueError(f"the demo needs at least one frame, got {frames}")
    out = Path(out_dir)
    print(f"rendering {frames} frames of a slowly deforming dark object (100x100 px, noise and blur) ...")
    images = render_demo_frames(frames, seed=seed)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OSError(f"cannot create {out}: {err}") from None
    video = write_video(out / f"{VIDEO_STEM}.mp4", images, fps=FPS)
    opts = TrackOptions(config=config.ga, tracking=config.track, config_source=config.source, chunk=chunk or frames,
                        seed=seed, progress=False, quiet=True, fps=FPS, overwrite=True)
    picks = {int(round(i * (frames - 1) / (_PANELS - 1))) for i in range(_PANELS)} if frames > 1 else {0}
    table = _Table(picks)
    print(f"tracking with the {config.source} GA (the first call compiles: {COMPILE_HINT}; then a few ms "
          "a frame) ...\n")
    table.print_header()
    summary = run_tracking(resolve_inputs([str(video)]), out, opts, on_record=table.row)
    results = Path(summary["recordings"][0]["out"])
    figure = _figure(table.kept, out / "figure.png") if table.kept else None
    print()
    print(f"{summary['frames']} frames: {summary['ok']} ok, {summary['infeasible']} infeasible, "
          f"{summary['failed']} failed, "
          f"{summary['form_closure']} in form closure; {summary['fps']:.1f} frames/s after "
          f"{summary['compile_seconds']:.1f} s of compilation; total {time.perf_counter() - t0:.1f} s")
    video_out = (summary["recordings"][0].get("video") or {}).get("video")
    print(f"results in {out}/:")
    print(f"  {video.name:<24} the rendered input video")
    print(f"  {'summary.json':<24} counts and timings over all" + (f"; {'figure.png'}: paper-style panel (a-f)"
                                                                    if figure else ""))
    print(f"  {results.name + '/':<24} the outputs of `jaxgrasp track` for that video:")
    print(f"    {'grasps.jsonl':<22} one record per frame; {'grasps.csv'}: the same as a table")
    print(f"    {'annotated/':<22} NNNNN.png per frame; "
          f"{(Path(video_out).name if video_out else '-')}: the annotated video")
    print(f"    {'summary.json':<22} the video's counts and timings")
    return summary
