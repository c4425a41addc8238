"""A run's identity is its inputs and its settings (issue 25, item 1): ``jaxgrasp track
--resume`` with any setting that changes a record changed exits 2 naming the setting, its
value then and now, and leaves the run as it was; settings that change no record do not
block a resume; a run that recorded no settings is not resumed; ``--overwrite`` starts
afresh. The same for sweeps: the package version and the base config's content.

One tracked run (the tiny GA of tests/helpers.py) is shared by the refusals: each refusal
runs on a copy of it and stops before any tracking. The tests that use it are slow (its
compile); the refusals themselves take milliseconds.
"""
from __future__ import annotations

import json
import shutil

import pytest
from helpers import TINY_TOML, image_folder, recording_dir, records  # tests/helpers.py

import jaxgrasp
from jaxgrasp import cli
from jaxgrasp.pipeline import identity
from jaxgrasp.render import render_demo_frames

N_FRAMES = 8


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """(the recording, the config file, the finished run's DIR): 8 frames tracked once, in
    chunks of 4."""
    root = tmp_path_factory.mktemp("first")
    cfg = root / "tiny.toml"
    cfg.write_text(TINY_TOML)
    folder = image_folder(root / "seq", render_demo_frames(N_FRAMES, size=64))
    out = root / "out"
    assert cli.main(_argv(folder, cfg, out)) == 0
    assert len(records(out)) == N_FRAMES
    return folder, cfg, out


def _argv(folder, cfg, out, *extra):
    return ["track", str(folder), "--config", str(cfg), "--out", str(out), "--chunk", "4", "--bucket", "128",
            "--no-annotated", "-q", *extra]


def _copy(out, tmp_path):
    dst = tmp_path / "out"
    shutil.copytree(out, dst)
    return dst


def _snapshot(out) -> dict:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


#: (the options changed on --resume, the settings field, its value then, its value now)
CHANGED = [
    (["--config", "paper"], "config (--config)", None, "'paper (jaxgrasp/configs/paper.toml)'"),
    (["--mm-per-px", "0.5"], "mm_per_px (--mm-per-px)", "1.0", "0.5"),
    (["--boundary", "pixels"], "boundary_model (--boundary)", "'subpixel'", "'pixels'"),
    (["--objective", "epsilon"], "ga.objective (--objective)", "'paper'", "'epsilon'"),
    (["--normal-tolerance", "2"], "ga.normal_tolerance_deg (--normal-tolerance)", "0.0", "2.0"),
    (["--slide-tolerance-mm", "0.25"], "ga.slide_tolerance_mm (--slide-tolerance or --slide-tolerance-mm)", "0.0",
     "0.25"),
    (["--solver", "exact"], "solver (--solver)", "'ga'", "'exact'"),
    (["--cold"], "warm (--cold)", "True", "False"),
    (["--object", "dark"], "segment.object (--object)", "'auto'", "'dark'"),
    (["--min-contrast", "10"], "segment.min_contrast (--min-contrast)", "20.0", "10.0"),
    (["--threshold", "100"], "segment.threshold (--threshold)", "None", "100.0"),
    (["--refine"], "refine (--refine)", "None", "{"),
    (["--seed", "1"], "seed (--seed)", "0", "1"),
    (["--window", "5"], "window (--window)", "3", "5"),
    (["--resample-mm", "2"], "resample_mm (--resample-mm)", "None", "2.0"),
    (["--min-points", "20"], "min_points (--min-points)", "16", "20"),
    (["--bucket", "192"], "bucket (--bucket)", "128", "192"),
]


@pytest.mark.slow  # (the shared first run compiles the GA)
@pytest.mark.parametrize("extra, field, then, now", CHANGED, ids=[c[1].split()[0] for c in CHANGED])
def test_a_changed_setting_is_refused_on_resume(first, tmp_path, capsys, extra, field, then, now):
    folder, cfg, out = first
    out = _copy(out, tmp_path)
    before = _snapshot(out)
    capsys.readouterr()
    rc = cli.main(_argv(folder, cfg, out, "--resume", *extra))
    err = capsys.readouterr().err
    assert rc == 2, err
    then = repr(str(cfg)) if then is None else then
    assert f"{field} {then} then, {now}" in err, err
    assert "--overwrite" in err and "Traceback" not in err
    assert _snapshot(out) == before  # nothing written, nothing deleted


@pytest.mark.slow
def test_the_config_file_content_and_the_package_version_are_checked(first, tmp_path, capsys, monkeypatch):
    folder, cfg, out = first
    out = _copy(out, tmp_path)
    text = cfg.read_text()
    try:  # the same file, edited: its [track] policy changes the warm frames
        cfg.write_text(text.replace("warm_stall_generations = 20", "warm_stall_generations = 30"))
        capsys.readouterr()
        assert cli.main(_argv(folder, cfg, out, "--resume")) == 2
        err = capsys.readouterr().err
        assert "config_sha256 (--config: the file's content)" in err, err
        assert "track.warm_stall_generations 20 then, 30 now" in err, err
        cfg.write_text(text + "# a comment only\n")  # the content alone
        assert cli.main(_argv(folder, cfg, out, "--resume")) == 2
        err = capsys.readouterr().err
        assert "config_sha256" in err and "track." not in err and "ga." not in err, err
    finally:
        cfg.write_text(text)
    monkeypatch.setattr(identity, "__version__", "99.0.0")
    assert cli.main(_argv(folder, cfg, out, "--resume")) == 2
    err = capsys.readouterr().err
    assert f"jaxgrasp (the jaxgrasp version) {jaxgrasp.__version__!r} then, '99.0.0' now" in err, err


@pytest.mark.slow
def test_settings_that_change_no_record_do_not_block_a_resume(first, tmp_path, capsys):
    folder, cfg, out = first
    out = _copy(out, tmp_path)
    jsonl = recording_dir(out) / "grasps.jsonl"
    kept = jsonl.read_text().splitlines(keepends=True)[:4]
    jsonl.write_text("".join(kept))  # frames 4 to 7 left: one chunk of 4, the program the first run compiled
    moved = tmp_path / "moved.toml"
    shutil.copy(cfg, moved)  # the same config file's content, elsewhere
    capsys.readouterr()
    rc = cli.main(["track", str(folder), "--config", str(moved), "--out", str(out), "--bucket", "128", "--resume",
                   "--chunk", "16", "--annotate-scale", "2", "--no-pngs", "--fps", "5", "--progress", "-q",
                   "--no-compile-cache"])
    assert rc == 0, capsys.readouterr().err
    recs = records(out)
    assert [r["frame"] for r in recs] == list(range(N_FRAMES))
    assert jsonl.read_text().startswith("".join(kept))  # the first records kept as they were
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == N_FRAMES and summary["frames_this_run"] == N_FRAMES - 4


@pytest.mark.slow
def test_settings_json_is_written_and_compared_field_by_field(first):
    _, cfg, out = first
    settings = json.loads((out / identity.SETTINGS_FILE).read_text())
    assert settings["jaxgrasp"] == jaxgrasp.__version__ and settings["config"] == str(cfg)
    assert settings["mm_per_px"] == 1.0 and settings["bucket"] == 128 and settings["warm"] is True
    assert not {"chunk", "annotate", "pngs", "progress", "quiet", "fps", "scale"} & set(settings)
    assert all(not isinstance(v, dict) or k == "refine" for k, v in settings.items())  # flat: one field a value


@pytest.mark.slow
def test_a_run_without_settings_is_refused_and_overwrite_starts_afresh(first, tmp_path, capsys):
    folder, cfg, out = first
    out = _copy(out, tmp_path)
    (out / identity.SETTINGS_FILE).unlink()  # as a run of the version before settings were recorded
    before = _snapshot(out)
    capsys.readouterr()
    assert cli.main(_argv(folder, cfg, out, "--resume")) == 2
    err = capsys.readouterr().err
    assert "settings.json" in err and "--overwrite" in err and "Traceback" not in err, err
    assert _snapshot(out) == before
    assert cli.main(_argv(folder, cfg, out, "--overwrite", "--seed", "1")) == 0
    assert json.loads((out / identity.SETTINGS_FILE).read_text())["seed"] == 1
    assert cli.main(_argv(folder, cfg, out, "--resume", "--seed", "1")) == 0  # its own settings: resumed
    assert cli.main(_argv(folder, cfg, out, "--resume")) == 2
    assert "seed (--seed) 1 then, 0 now" in capsys.readouterr().err


# ============================================================================ sweeps
#: A sweep of 2 rows (one configuration, two shapes, one seed) over a base config file.
SWEEP = """
[sweep]
base = "{base}"
seeds = 1
gap = false
[[shapes]]
source = "synthetic"
count = 2
spacing_mm = 4.0
"""


class _NoChunks:
    """A backend that runs no chunk: the sweep's folder and identity are written, and what
    ``--resume`` checks is checked, without a compilation."""

    name = "none"

    def map(self, tasks, shapes):
        return iter(())


def test_a_sweep_is_refused_when_its_base_config_or_the_version_changed(tmp_path, monkeypatch):
    from jaxgrasp.pipeline import ResumeError
    from jaxgrasp.sweep import load_spec, run_sweep
    from jaxgrasp.sweep import run as sweep_run

    base = tmp_path / "base.toml"
    text = '[ga]\ngeneration_size = 40\npolish = "none"\n'
    base.write_text(text)
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.format(base=base))
    out = tmp_path / "sw"
    go = lambda **kw: run_sweep(load_spec(str(sweep)), out, backend=_NoChunks(), quiet=True, **kw)
    go()
    go(resume=True)  # the same sweep: resumed
    base.write_text(text + "# edited\n")  # the content, not a value
    with pytest.raises(ResumeError, match=r"the base config file's content \(base_sha256\).*--overwrite"):
        go(resume=True)
    base.write_text(text.replace("40", "50"))  # a value too
    with pytest.raises(ResumeError, match=r"base_config.generation_size: 40 then, 50 now.*base_sha256"):
        go(resume=True)
    base.write_text(text)
    go(resume=True)
    monkeypatch.setattr(sweep_run, "__version__", "99.0.0")
    with pytest.raises(ResumeError, match=rf"the jaxgrasp version \(jaxgrasp\): '{jaxgrasp.__version__}' then, "
                                          r"'99.0.0' now"):
        go(resume=True)
    go(overwrite=True)  # afresh: the new identity
    go(resume=True)
