"""Presets load, validate and run; experiment commands run end to end and write their results."""

import csv

import jax
import pytest

import envs
from evojax_rl import settings, trainer
from evojax_rl.cli import main
from evojax_rl.experiments import STUDIES

ENVS = ["CartPole-v1", "MountainCar-v0"]


@pytest.mark.parametrize("env_id", ENVS)
@pytest.mark.parametrize("preset", sorted(settings.presets()))
def test_preset_loads_validates_and_runs(env_id, preset):
    env = envs.make(env_id)
    resolved = settings.resolve(env_id, preset=preset, overrides={"generations": 2, "pop": 20, "elites": 2,
                                                                  "selection.size": 4, "episodes": 1,
                                                                  "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, env)
    result = trainer.evolve(env, config, params, termination, evaluation=evaluation, mesh=None)
    assert len(result.history) == 2 and result.env_steps > 0


@pytest.mark.parametrize("env_id", envs.registered())
@pytest.mark.parametrize("preset", sorted(settings.presets()))
def test_preset_builds_on_every_env(env_id, preset):
    """Every preset validates on every env, LunarLander's included (running those is `test_lunar_lander_cli`'s:
    a LunarLander compilation takes minutes)."""
    config, params, _, termination = settings.build(settings.resolve(env_id, preset=preset), envs.make(env_id))
    assert config.pop_size > config.elites and termination.generations == config.generations


def test_env_table_inherits_another_envs_table(tmp_path, monkeypatch):
    (tmp_path / "p.toml").write_text('pop = 64\n[env.A]\nelites = 3\nepisodes = 2\n'
                                     '[env.B]\ninherit = "A"\nepisodes = 5\n[env.C]\ninherit = "B"\n')
    monkeypatch.setattr(settings, "PRESET_DIR", tmp_path)
    assert settings.load_preset("p", "B") == {"pop": 64, "elites": 3, "episodes": 5}
    assert settings.load_preset("p", "C") == settings.load_preset("p", "B")


def test_continuous_lunar_lander_inherits_the_discrete_ones_ga():
    continuous, discrete = settings.resolve("LunarLanderContinuous-v3"), settings.resolve("LunarLander-v3")
    for key in ("pop", "generations", "crossover.rate", "mutation.rate", "mutation.decay", "policy.hidden",
                "horizon.start", "eval.refill"):
        assert continuous[key] == discrete[key] != settings.defaults()[key]


@pytest.mark.parametrize("tables, error", [
    ('[env.A]\ninherit = "B"\n', "env.A.inherit = 'B' is not allowed; there is no such env table"),
    ('[env.A]\ninherit = "B"\n[env.B]\ninherit = "A"\n', "env.B.inherit = 'A' is not allowed; it inherits itself"),
])
def test_bad_inherit_is_one_clear_error(tmp_path, monkeypatch, tables, error):
    (tmp_path / "p.toml").write_text("pop = 64\n" + tables)
    monkeypatch.setattr(settings, "PRESET_DIR", tmp_path)
    with pytest.raises(ValueError, match=f"p.toml: {error}"):
        settings.load_preset("p", "A")


def test_paper_preset_is_the_papers_algorithm():
    s = settings.resolve("MountainCar-v0", preset="paper")
    assert s["pop"] == 50 and s["elites"] > 0
    assert (s["crossover.kind"], s["crossover.rate"]) == ("random", 0.7)
    assert (s["mutation.kind"], s["mutation.rate"]) == ("random_reset+swap", 0.2)
    assert (s["immigrants.decay"], s["immigrants.p_init"]) == ("gaussian", 0.5)
    assert s["sharing.enabled"] and s["frontier.enabled"]
    assert not settings.resolve("CartPole-v1", preset="paper")["frontier.enabled"]


@pytest.mark.parametrize("env_id", envs.registered())
def test_paper_preset_inherits_no_tuned_algorithm_choice(env_id):
    """The tuned preset is the base layer: a paper run may keep its speed settings (eval.*) and stopping rule
    (termination.*), but every other setting must be the same on every env (bar MountainCar's frontier)."""
    algorithm = lambda s: {k: v for k, v in s.items()  # noqa: E731
                           if not k.startswith(("eval.", "termination.", "frontier."))}
    assert algorithm(settings.resolve(env_id, preset="paper")) == algorithm(
        settings.resolve("CartPole-v1", preset="paper"))


def _study_build(env_id, overrides):
    """(resolved settings, built run objects as one hashable tuple) of the paper preset with `overrides`."""
    resolved = settings.resolve(env_id, preset="paper", overrides=overrides)
    config, params, evaluation, termination = settings.build(resolved, envs.make(env_id))
    return resolved, (config, tuple(float(x) for x in jax.tree.leaves(params)), evaluation, termination)


def test_every_study_resolves_on_its_env():
    """Every variant of every study builds on its env; each override is in the resolved settings and reaches the
    built run objects (dropping one that changes a setting changes what is built); a study's variants build
    different runs."""
    for study in STUDIES.values():
        builds = []
        for label, variant in study.variants.items():
            overrides = {**study.base, **variant}
            resolved, built = _study_build(study.env_id, overrides)
            builds.append(built)
            for key, value in overrides.items():
                where = f"{study.name} / {label}: {key} = {value!r}"
                assert resolved[key] == value, where
                try:
                    dropped, without = _study_build(study.env_id, {k: v for k, v in overrides.items() if k != key})
                except ValueError:
                    continue  # without it the variant does not validate: it is used
                if dropped[key] != value:
                    assert without != built, f"{where} does not reach the built config / params / termination"
        assert len(set(builds)) == len(builds), f"{study.name}: two variants build the same run"


def test_experiment_command_writes_csv_png_and_summary(tmp_path, capsys):
    argv = ["experiment", "mutation-rate", "--env", "CartPole-v1", "--seeds", "2", "--out", str(tmp_path),
            "--set", "generations=3", "--set", "pop=16", "--set", "elites=2", "--set", "selection.size=4"]
    assert main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "mutation-rate.csv")))
    assert len(rows) == 4 * 2 * 3  # variants x seeds x generations
    assert {r["variant"] for r in rows} == set(STUDIES["mutation-rate"].variants)
    assert (tmp_path / "mutation-rate.png").stat().st_size > 1000
    summary = (tmp_path / "mutation-rate.md").read_text()
    assert "paper's claim" in summary and "p_m 0.2" in summary
    assert "mutation-rate: 4 variants x 2 seeds" in capsys.readouterr().out


def test_experiment_bad_name_is_one_line(capsys):
    assert main(["experiment", "nope"]) == 2
    assert "NAME" in capsys.readouterr().err


def test_experiment_on_the_tuned_preset_says_so_and_logs_its_programs(tmp_path, capsys, monkeypatch):
    from evojax_rl.experiments import runner

    monkeypatch.setattr(runner, "PROGRESS_EVERY_S", 0.0)  # every generation's line, as a long program's would be
    argv = ["experiment", "sharing", "--env", "CartPole-v1", "--preset", "tuned", "--seeds", "2", "--out",
            str(tmp_path), "--set", "generations=3", "--set", "pop=16", "--set", "elites=2"]
    assert main(argv) == 0
    assert "`tuned` preset" in (tmp_path / "sharing.md").read_text()
    err = capsys.readouterr().err
    # sharing on / off are two static configurations: two programs, each compiled, run generation by generation
    # (the last one's line is its "done") and done
    for g in (1, 2):
        what = f"sharing: program {g}/2 (2 runs x 3 generations)"
        lines = [line for line in err.splitlines() if what in line]
        assert [line.split(": ")[-1].split(" in ")[0].split(" after ")[0] for line in lines] == [
            "compiling", "compiled", "generation 1/3", "generation 2/3", "done"], lines


def test_a_killed_study_resumes_from_its_finished_programs(tmp_path, capsys, monkeypatch):
    from evojax_rl.experiments import runner

    argv = ["experiment", "sharing", "--env", "CartPole-v1", "--preset", "tuned", "--seeds", "2", "--set",
            "generations=3", "--set", "pop=16", "--set", "elites=2"]
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main([*argv, "--out", str(whole)]) == 0
    real, calls = runner.run_group, []

    def killed_in_the_second_program(*args, **kwargs):
        calls.append(len(calls) + 1)
        if len(calls) == 2:
            raise RuntimeError("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "run_group", killed_in_the_second_program)
    with pytest.raises(RuntimeError, match="killed"):
        main([*argv, "--out", str(killed)])
    kept = killed / "sharing.partial"
    assert sorted(p.name for p in kept.iterdir()) == ["program-1.npz"]
    assert not (killed / "sharing.md").exists()
    capsys.readouterr()

    # without --resume the study would overwrite the kept program: one line, exit 2, the file untouched
    before = (kept / "program-1.npz").read_bytes()
    assert main([*argv, "--out", str(killed)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--resume" in err and "sharing.partial" in err
    assert (kept / "program-1.npz").read_bytes() == before

    calls.clear()
    monkeypatch.setattr(runner, "run_group", lambda *args, **kwargs: calls.append(1) or real(*args, **kwargs))
    assert main([*argv, "--out", str(killed), "--resume"]) == 0
    assert len(calls) == 1  # only the second program ran
    assert "sharing: program 1/2 (2 runs x 3 generations): finished before" in capsys.readouterr().err
    assert not kept.exists()  # the results are written, the kept programs removed
    assert (killed / "sharing.csv").read_text() == (whole / "sharing.csv").read_text()


def test_a_kept_program_is_taken_only_under_its_key(tmp_path):
    import numpy as np

    from evojax_rl.experiments import resume

    series = {"best": np.arange(6, dtype=np.float32).reshape(1, 2, 3)}
    resume.save(tmp_path, 1, "key A", series, 12.5)
    found, seconds = resume.load(tmp_path, 1, "key A")
    assert np.array_equal(found["best"], series["best"]) and found["best"].dtype == np.float32 and seconds == 12.5
    assert resume.load(tmp_path, 1, "key B") is None  # other settings or code: run again
    assert resume.load(tmp_path, 2, "key A") is None  # never kept
    (tmp_path / "program-1.npz").write_bytes(b"not a zip file")
    assert resume.load(tmp_path, 1, "key A") is None  # unreadable: run again
    assert resume.is_kept(tmp_path, 1) and resume.holds_programs(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["program-1.npz"]  # no temporary file left


def test_a_study_of_several_processes_cannot_resume(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    assert main(["experiment", "sharing", "--resume", "--out", str(tmp_path)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_experiment_unknown_preset_is_one_line(tmp_path, capsys):
    assert main(["experiment", "sharing", "--preset", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--preset" in err and "nope" in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())
