"""Seeing a run: `evojax-rl plot` on finished, killed and log-only run folders, `eval --video` (GIF and MP4 of the
champion in Gymnasium's renderer), and the study plots drawn from the committed CSVs."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evojax_rl import plots, run_dir
from evojax_rl.cli import main
from evojax_rl.deploy import gym_returns
from evojax_rl.experiments import STUDIES, report

ROOT = Path(__file__).resolve().parent.parent
CARTPOLE_FRAME = (600, 400)  # Gymnasium's CartPole-v1 render size, width x height
CARTPOLE_FRAME_MS = 20  # its render_fps is 50


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny finished CartPole-v1 run (the target is out of reach: all 3 generations)."""
    out = tmp_path_factory.mktemp("plots") / "run"
    argv = ["run", "CartPole-v1", "--pop", "32", "--generations", "3", "--set", "policy.hidden=[4]", "--target",
            "1000", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def falling(run, tmp_path_factory):
    """The run with its champion's genes zeroed: it always pushes left, so its episodes last about 10 steps.

    The evolved champion balances for all 500 steps, and Pillow's GIF encoding (~14 ms a frame) would then take
    most of this file's time; what is recorded does not depend on how well the policy plays.
    """
    out = tmp_path_factory.mktemp("plots") / "falling"
    shutil.copytree(run, out)
    env_id, spec, genome = run_dir.load_champion(run)
    run_dir.write_champion(out, env_id, spec, np.zeros_like(genome))
    return out


def _assert_drawn(png: Path):
    """The PNG is plots.FIGSIZE at plots.DPI and not blank (many colours, a good share of non-white pixels)."""
    with Image.open(png) as image:
        assert image.size == (plots.FIGSIZE[0] * plots.DPI, plots.FIGSIZE[1] * plots.DPI)
        pixels = np.asarray(image.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50
    assert (pixels < 250).any(axis=-1).mean() > 0.05


def test_plot_draws_a_finished_run(run, capsys):
    assert main(["plot", str(run)]) == 0
    assert capsys.readouterr().out.strip() == f"{run / 'log.png'}: 3 generations"
    _assert_drawn(run / "log.png")


def test_plot_draws_a_log_only_folder_and_leaves_out_a_row_being_written(run, tmp_path, capsys):
    """A killed run may hold only log.csv, its last row cut short: the complete rows are drawn."""
    log = (run / "log.csv").read_text()
    (tmp_path / "log.csv").write_text(log + log.splitlines()[-1][:12])
    assert run_dir.env_id_of(tmp_path) is None
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "killed.png")]) == 0
    assert "3 generations" in capsys.readouterr().out
    _assert_drawn(tmp_path / "killed.png")


def test_plot_of_a_run_in_progress_reads_the_env_from_config(run, tmp_path):
    shutil.copy(run / "config.toml", tmp_path)
    shutil.copy(run / "log.csv", tmp_path)
    assert run_dir.env_id_of(tmp_path) == "CartPole-v1"
    assert plots.plot_run(tmp_path) == (tmp_path / "log.png", 3)


@pytest.mark.parametrize("argv,field", [
    (["plot", "/nonexistent-run"], "RUN_DIR"),
    (["plot", "."], "log.csv"),
    (["plot", "header-only"], "no generation yet"),
    (["plot", "corrupt"], "corrupt"),
    (["plot", "one-row", "--out", "x.nope"], "--out"),
    (["plot", "one-row", "--out", "no-folder/x.png"], "--out"),
])
def test_bad_plot_input_is_one_line_and_exit_2(argv, field, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "header-only").mkdir()
    (tmp_path / "header-only" / "log.csv").write_text(",".join(run_dir.LOG_COLUMNS) + "\n")
    (tmp_path / "corrupt").mkdir()
    (tmp_path / "corrupt" / "log.csv").write_text("generation,best\n0,1.0\n")
    (tmp_path / "one-row").mkdir()
    (tmp_path / "one-row" / "log.csv").write_text(",".join(run_dir.LOG_COLUMNS) + "\n" + ",".join(["1"] * 10) + "\n")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err and "Traceback" not in err
    assert not list(tmp_path.rglob("*.png"))


def test_eval_video_gif_is_the_champions_episode_in_gymnasiums_renderer(falling, tmp_path, capsys):
    """One frame after the reset and one per step, at Gymnasium's render size and rate.

    GIF (Pillow) stores identical consecutive frames once with their durations added, so the frames recorded are
    counted from the play time: (steps + 1) x 20 ms.
    """
    pytest.importorskip("imageio", reason="the `video` extra is not installed")
    gif = tmp_path / "champion.gif"
    assert main(["eval", str(falling), "--episodes", "1", "--video", str(gif), "--video-episodes", "1"]) == 0
    env_id, spec, genome = run_dir.load_champion(falling)
    steps = int(gym_returns(env_id, spec, genome, 1)[0])  # CartPole pays 1 per step: the return is the length
    captured = capsys.readouterr()
    assert "[gymnasium]" in captured.out  # --video implies --gym
    assert f"1 episode(s), {steps + 1} frames at 50 fps, returns {steps:.2f}" in captured.err
    with Image.open(gif) as image:
        assert image.size == CARTPOLE_FRAME
        durations = []
        for i in range(image.n_frames):
            image.seek(i)
            durations.append(image.info["duration"])
    assert sum(durations) == (steps + 1) * CARTPOLE_FRAME_MS
    assert 1 < len(durations) <= steps + 1


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # count_frames_and_secs starts ffmpeg
def test_video_mp4_has_one_frame_per_step_and_the_reset(falling, tmp_path):
    imageio = pytest.importorskip("imageio", reason="the `video` extra is not installed")
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the `video` extra is not installed")
    from evojax_rl import video

    mp4 = tmp_path / "champion.mp4"
    env_id, spec, genome = run_dir.load_champion(falling)
    video.check(mp4)
    played, fps = video.record(mp4, env_id, spec, genome, episodes=2, seed=3)
    assert [r for r, _ in played] == list(gym_returns(env_id, spec, genome, 2, seed=3))
    assert fps == 50
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames == sum(steps + 1 for _, steps in played)
    with imageio.v2.get_reader(mp4) as reader:
        assert tuple(reader.get_meta_data()["size"]) == CARTPOLE_FRAME


@pytest.mark.parametrize("name,missing,field", [
    ("x.avi", None, "allowed suffixes: .gif, .mp4"),
    ("no-folder/x.gif", None, "is not a folder"),
    ("x.mp4", "imageio_ffmpeg", "imageio-ffmpeg"),
    ("x.gif", "imageio", "needs imageio: pip install imageio (or, from the evojax-rl source folder, the `video` "
                         "extra: pip install '.[video]')"),
])
def test_bad_video_input_is_one_line_and_exit_2(run, name, missing, field, tmp_path, monkeypatch, capsys):
    if missing:
        monkeypatch.setitem(sys.modules, missing, None)  # as if not installed: importing it raises ImportError
    assert main(["eval", str(run), "--video", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err
    assert not list(tmp_path.iterdir())


def test_study_csvs_read_back_and_draw(tmp_path):
    """Every committed study CSV reads back into what write_csv wrote, and draws."""
    series = {"best": np.arange(24.0).reshape(2, 3, 4), "frontier_low": np.arange(48.0).reshape(2, 3, 4, 2)}
    result = {"labels": ["a 1", "b 2"], "series": series, "env_id": "CartPole-v1"}
    report.write_csv(tmp_path / "x.csv", result)
    back = report.read_csv(tmp_path / "x.csv", "CartPole-v1")
    assert back["labels"] == result["labels"] and back["env_id"] == "CartPole-v1"
    assert set(back["series"]) == set(series)
    for key, value in series.items():
        np.testing.assert_array_equal(back["series"][key], value)
    for name, study in STUDIES.items():
        result = report.read_csv(ROOT / "docs" / "experiments" / f"{name}.csv", study.env_id)
        assert len(result["labels"]) == len(study.variants)
        report.write_plot(tmp_path / f"{name}.png", study, result)
        with Image.open(tmp_path / f"{name}.png") as image:
            assert image.size[1] > 300
