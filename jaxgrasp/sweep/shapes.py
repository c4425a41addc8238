"""The shapes of a sweep: every ``[[shapes]]`` source read into host boundaries with ids.

A shape's id is ``name:index`` (``synthetic:17``, ``ctc:42`` the time step,
``recordings:cloth/00012``), stable for the same source, so that rows, the optima cache
and ``--resume`` refer to shapes by id. Frames without a boundary (no object, too small)
are skipped with a warning. Boundaries are kept as numpy arrays on their bucket, so a
chunk's batch is one fancy index per field, and a :class:`ShapeSet` pickles small enough
to send to workers.
"""
from __future__ import annotations

import hashlib
import warnings
from collections.abc import Iterable

import numpy as np

from ..boundary import MAX_BUCKET, Boundary, bucket_for
from .spec import ShapeSpec, SweepSpecError

__all__ = ["ShapeSet", "SweepWarning", "load_shapes"]


class SweepWarning(UserWarning):
    """Something of a sweep was skipped (frames without a boundary, shapes too large for
    the exhaustive optimum)."""


class ShapeSet:
    """The shapes of a sweep by id, as host boundaries on their buckets.

    Args:
      items: (id, unbatched ``Boundary``) pairs in order; each boundary on its bucket.
    """

    def __init__(self, items: Iterable[tuple[str, Boundary]]):
        self.ids: list[str] = []
        self._index: dict[str, int] = {}
        by_bucket: dict[int, list] = {}
        self._where: list[tuple[int, int]] = []  # (bucket, position in that bucket's stack)
        for sid, b in items:
            if sid in self._index:
                raise ValueError(f"shape id {sid!r} twice")
            host = b.to_host()
            self._index[sid] = len(self.ids)
            self.ids.append(sid)
            group = by_bucket.setdefault(int(host.bucket), [])
            self._where.append((int(host.bucket), len(group)))
            group.append(host)
        # one stacked array per field and bucket: a chunk's batch is a fancy index
        self._stacks = {k: Boundary(*(np.stack(fields) for fields in zip(*v))) for k, v in by_bucket.items()}
        self._counts = [int(self._stacks[k].count[i]) for k, i in self._where]

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, sid: str) -> bool:
        return sid in self._index

    def bucket(self, sid: str) -> int:
        """The bucket shape ``sid`` runs on."""
        return self._where[self._index[sid]][0]

    def points(self, sid: str) -> int:
        """Shape ``sid``'s number of boundary points N."""
        return self._counts[self._index[sid]]

    def boundary(self, sid: str) -> Boundary:
        """Shape ``sid`` as an unbatched host ``Boundary`` on its bucket."""
        bucket, i = self._where[self._index[sid]]
        return Boundary(*(f[i] for f in self._stacks[bucket]))

    def batch(self, sids: list[str]) -> Boundary:
        """The shapes ``sids`` (all of one bucket, repeats allowed) as a batched host
        ``Boundary`` in that order.

        Raises:
          ValueError: shapes of different buckets.
        """
        where = [self._where[self._index[s]] for s in sids]
        buckets = {b for b, _ in where}
        if len(buckets) != 1:
            raise ValueError(f"a batch needs shapes of one bucket, got buckets {sorted(buckets)}")
        idx = np.asarray([i for _, i in where])
        return Boundary(*(f[idx] for f in self._stacks[buckets.pop()]))

    def fingerprint(self) -> dict:
        """The shapes' identity for ``--resume``: their count, and a SHA-256 of their ids,
        point counts and points."""
        digest = hashlib.sha256()
        for sid in self.ids:
            b = self.boundary(sid)
            digest.update(sid.encode())
            digest.update(np.ascontiguousarray(b.points[: int(b.count)], np.float32).tobytes())
        return {"n_shapes": len(self.ids), "sha256": digest.hexdigest()}


def load_shapes(specs: Iterable[ShapeSpec], source: str = "sweep") -> ShapeSet:
    """Read every shape source of a sweep.

    Args:
      specs: the sweep's ``ShapeSpec`` s.
      source: the sweep file's name for messages.

    Returns:
      A :class:`ShapeSet`.

    Raises:
      SweepSpecError: a fixed bucket smaller than a shape, or a source without shapes.
      VisionError, DataNotFoundError: unreadable recordings or missing data.
    """
    items = []
    for n, spec in enumerate(specs):
        where = f"[[shapes]] #{n + 1}"
        pairs = _source_boundaries(spec)
        if spec.count is not None:
            pairs = pairs[: spec.count]
        if not pairs:
            raise SweepSpecError(source, where, f"source '{spec.source}' gave no shapes")
        need = max(int(b.count) for _, b in pairs)
        if spec.bucket == "common":
            bucket = bucket_for(need)
        elif spec.bucket == "shape":
            bucket = None
        else:
            bucket = int(spec.bucket)
            if need > bucket:
                raise SweepSpecError(source, f"{where} bucket", f"{bucket} is smaller than a shape of {need} points")
        items.extend((f"{spec.name}:{key}", b if bucket is None else b.repad(bucket)) for key, b in pairs)
    return ShapeSet(items)


def _source_boundaries(spec: ShapeSpec) -> list[tuple[str, Boundary]]:
    """(key, host Boundary on its own smallest bucket) of every shape of one source."""
    o = spec.options
    window = {} if spec.window is None else {"window": spec.window}
    if spec.source == "synthetic":
        from ..shapes import synthetic_suite

        suite = synthetic_suite(o.get("seed", 0), n_sequences=o.get("n_sequences", 20), frames=o.get("frames", 10),
                                spacing_mm=o.get("spacing_mm", 1.0))
        shapes = suite.shapes()[: spec.count] if spec.count else suite.shapes()
        return [(str(i), Boundary.from_points(p, **window).to_host()) for i, p in enumerate(shapes)]
    vision = dict(mm_per_px=o.get("mm_per_px", 1.0), resample_mm=o.get("resample_mm"), max_bucket=MAX_BUCKET,
                  **window)
    from .. import datasets

    if spec.source == "ctc":
        path = datasets.ctc_track_path(o.get("sequence", "02_ST"), o.get("cell", 3), data_dir=o.get("data_dir"))
        frames = datasets.ctc_boundaries(path, **vision)
    elif spec.source == "masks":
        frames = datasets.mask_boundaries(o["path"], object=o.get("object", "light"), **vision)
    elif spec.source == "mpeg7":
        paths = datasets.mpeg7_paths(o.get("classes"), data_dir=o.get("data_dir"))
        frames = datasets.silhouette_boundaries(paths[: spec.count] if spec.count else paths,
                                                object=o.get("object", "light"), **vision)
    else:
        return _recording_boundaries(spec, vision)
    return _kept(spec, [(str(f.index), f) for f in frames])


def _recording_boundaries(spec: ShapeSpec, vision: dict) -> list[tuple[str, Boundary]]:
    """Every frame of every recording, segmented as ``jaxgrasp track`` does."""
    from ..vision import SegmentParams, frame_boundary, iter_recording, resolve_inputs

    o = spec.options
    params = SegmentParams(object=o.get("object", "auto"))
    frames = []
    for rec in resolve_inputs(o["paths"]):
        for frame in iter_recording(rec):
            if spec.count is not None and len(frames) >= spec.count:
                break
            key = f"{rec.name}/{frame.number:05d}"
            if frame.gray is None:
                warnings.warn(f"sweep shapes: skipped {key}: {frame.error}", SweepWarning, stacklevel=3)
                continue
            frames.append((key, frame_boundary(frame.gray, index=frame.number, params=params,
                                               model=o.get("boundary", "subpixel"),
                                               min_points=o.get("min_points", 16), **vision)))
    return _kept(spec, frames)


def _kept(spec: ShapeSpec, frames: list) -> list[tuple[str, Boundary]]:
    """The frames with a boundary; the others are named in one warning."""
    ok = [(key, f.boundary.to_host()) for key, f in frames if f.ok]
    failed = [f"{key} ({f.reason})" for key, f in frames if not f.ok]
    if failed:
        shown = "; ".join(failed[:5]) + (" ..." if len(failed) > 5 else "")
        warnings.warn(f"sweep shapes '{spec.name}': skipped {len(failed)} of {len(frames)} frames without a "
                      f"boundary: {shown}", SweepWarning, stacklevel=3)
    return ok
