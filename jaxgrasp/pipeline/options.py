"""The options of a tracking run."""
from __future__ import annotations

import dataclasses

from ..boundary import DEFAULT_WINDOW
from ..choices import AUTO_MAX_POINTS, FRICTION_AUTO_MAX_POINTS
from ..ga.config import GAConfig
from ..friction.ga import FrictionGAConfig
from ..friction.track import check_hold
from ..problem import GraspProblem
from ..refine import RefineConfig
from ..regrasp import TrackConfig


class PipelineWarning(UserWarning):
    """Something in a tracking run was adjusted or left out (a bucket grown, no figure)."""


@dataclasses.dataclass
class TrackOptions:
    """Everything :func:`run_tracking` needs besides the recordings (the command's options).

    Attributes:
      config: the GA of cold frames.
      tracking: the warm-frame policy (the ``[track]`` table of the config file): the
        project's one policy, ``regrasp.TrackConfig``, as ``track`` uses it.
      config_source: where the config came from (recorded in summary.json).
      config_sha256: a SHA-256 of the config file's text (``configs.file_digest``; None:
        the default config or a config made in code): part of the run's identity.
      warm: warm-start every frame from the previous grasp (Case II) or not (Case I).
      mm_per_px: the scale in mm per pixel.
      window: the normal smoothing window k.
      min_points: the fewest boundary pixels accepted.
      resample_mm: resample boundaries to this spacing (None: every pixel).
      segment: keyword arguments of ``vision.segment``.
      chunk: frames per recording in one compiled call.
      seed: the random seed.
      bucket: the boundary bucket (None: from the first chunk, with room to grow).
      annotate: write annotated frames and a video.
      pngs: write the annotated PNGs (with ``annotate``).
      scale: upscaling of annotated frames (None: about 400 px on the long side).
      resume: keep the output folder's records and track only the frames without one
        (refused when the folder's records are of another recording), and draw again
        every annotated frame that is missing or cut short.
      overwrite: delete an earlier run's results in the output folder first (without
        ``resume`` or ``overwrite``, a folder that holds a run is refused).
      fps: the annotated video's frame rate (None: the input's, else 10).
      progress: draw the bar in place (None: when stderr is a terminal).
      quiet: no progress and no warnings about re-padding.
      boundary_model: ``"subpixel"`` (default) or ``"pixels"`` (``vision.frame_boundary``).
      refine: a ``refine.RefineConfig``: every grasp is refined along the boundary; None:
        the GA's grasp.
      solver: ``"ga"``; ``"exact"``, every frame's proven optimum (``certified``); or
        ``"auto"``, exact where the bucket holds at most ``certified.AUTO_MAX_POINTS``
        points, the GA beyond.
      problem: the grasp problem when it is not the config's four frictionless fingers:
        two, three or four fingers with friction (``GraspProblem``), planned frame by frame by
        ``friction.track.plan_frame`` (the frictional GA, warm-started, or its proof).
        None: ``config.problem``.
      hold: with a frictional problem, keep the previous grasp while it is feasible and
        within this fraction of the frame's best quality (``friction.track.hold_or_move``);
        None: every frame takes its planned grasp.
    """

    config: GAConfig = dataclasses.field(default_factory=GAConfig)
    tracking: TrackConfig = dataclasses.field(default_factory=TrackConfig)
    config_source: str = "default"
    config_sha256: str | None = None
    warm: bool = True
    mm_per_px: float = 1.0
    window: int = DEFAULT_WINDOW
    min_points: int = 16
    resample_mm: float | None = None
    segment: dict = dataclasses.field(default_factory=dict)
    chunk: int = 64
    seed: int = 0
    bucket: int | None = None
    annotate: bool = True
    pngs: bool = True
    scale: int | None = None
    resume: bool = False
    overwrite: bool = False
    fps: float | None = None
    progress: bool | None = None
    quiet: bool = False
    boundary_model: str = "subpixel"
    refine: RefineConfig | None = None
    solver: str = "ga"
    problem: GraspProblem | None = None
    hold: float | None = None

    def __post_init__(self):
        if self.hold is not None:
            if not self.frictional:
                raise ValueError("TrackOptions: hold keeps a frictional grasp (a problem of fingers with "
                                 "friction)")
            check_hold("TrackOptions", self.hold)

    @property
    def grasp_problem(self) -> GraspProblem:
        """The run's problem: ``problem``, or the config's four frictionless fingers."""
        return self.config.problem if self.problem is None else self.problem

    @property
    def auto_max_points(self) -> int:
        """The largest bucket ``--solver auto`` proves: the four-finger limit, or with
        friction the limit of its number of fingers (``choices.FRICTION_AUTO_MAX_POINTS``)."""
        return FRICTION_AUTO_MAX_POINTS[self.problem.fingers] if self.frictional else AUTO_MAX_POINTS

    @property
    def frictional(self) -> bool:
        """Whether the run plans a frictional problem (``friction.track``), not the paper's."""
        return self.problem is not None and not self.problem.frictionless

    @property
    def friction_config(self) -> FrictionGAConfig:
        """The frictional GA's parameters for this run: its defaults, with the config's
        ``travel_weight`` (as the config's separation and tolerances, it says what the
        frictional run plans)."""
        return FrictionGAConfig(travel_weight=self.config.travel_weight)
