"""Seeing a run: `evojax-rl plot` on finished, killed and log-only run folders."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evojax_rl import plots, run_dir
from evojax_rl.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny finished CartPole-v1 run (the target is out of reach: all 3 generations)."""
    out = tmp_path_factory.mktemp("plots") / "run"
    argv = ["run", "CartPole-v1", "--pop", "32", "--generations", "3", "--set", "policy.hidden=[4]", "--target",
            "1000", "--quiet", "--out", str(out)]
    assert main(argv) == 0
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
    assert plots.env_id_of(tmp_path) is None
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "killed.png")]) == 0
    assert "3 generations" in capsys.readouterr().out
    _assert_drawn(tmp_path / "killed.png")


def test_plot_of_a_run_in_progress_reads_the_env_from_config(run, tmp_path):
    shutil.copy(run / "config.toml", tmp_path)
    shutil.copy(run / "log.csv", tmp_path)
    assert plots.env_id_of(tmp_path) == "CartPole-v1"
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
