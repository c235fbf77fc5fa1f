"""`evojax-rl` command line: run | eval | plot | experiment | sweep | envs | presets | settings.

Every error in the user's input ends the command with one line on stderr (`evojax-rl: error: ...`, naming the
field, the value and what is allowed) and exit status 2, before anything in a run folder is touched.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from evojax_rl import machine


class UsageError(Exception):
    """Bad input from the user: reported as one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f"{self.prog}: {message}")


def _add_cache_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--compile-cache", metavar="DIR", help=(
        "persistent compilation cache folder, or `off` (default: $EVOJAX_RL_COMPILE_CACHE, "
        "$JAX_COMPILATION_CACHE_DIR, else $XDG_CACHE_HOME/evojax-rl/jax)"))


def _add_host_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--coordinator", metavar="HOST:PORT", help=(
        "join a run of several processes (one per host, the same command on each), coordinated by process 0 "
        "listening at HOST:PORT (default: $JAX_COORDINATOR_ADDRESS); only process 0 writes"))
    parser.add_argument("--num-processes", type=int, metavar="N", help="processes of that run")
    parser.add_argument("--process-id", type=int, metavar="I", help="this process's number, 0 to N-1")


def _join_hosts(args) -> bool:
    """Joins the processes named by the host flags (before anything uses jax); returns whether this process
    writes (process 0, or the only one)."""
    from evojax_rl import hosts

    try:
        hosts.initialize(args.coordinator, args.num_processes, args.process_id)
    except ValueError as err:  # "num_processes: ..." -> "--num-processes: ...", the flag's name
        field, _, rest = str(err).partition(":")
        raise UsageError(f"--{field.replace('_', '-')}:{rest}") from None
    return hosts.is_writer()


def _presets_epilog() -> str:
    from evojax_rl.settings import presets

    return "presets:\n" + "\n".join(f"  {name:8s} {text}" for name, text in presets().items())


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="evojax-rl", description="Neuroevolution of RL policies with a vectorised JAX GA.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="evolve a policy for an env", epilog=_presets_epilog(),
                         formatter_class=argparse.RawDescriptionHelpFormatter, description=(
        "Evolve a policy. Settings are layered: the env's tuned preset, --preset, --config, --set, then flags."))
    run.add_argument("env_id", metavar="ENV_ID", nargs="?", help="the env (optional with --resume)")
    run.add_argument("--pop", type=int, help="population size")
    run.add_argument("--generations", type=int)
    run.add_argument("--episodes", type=int, help="episodes per agent and generation")
    run.add_argument("--seed", type=int)
    run.add_argument("--preset", help="a named preset (see `evojax-rl presets`)")
    run.add_argument("--config", type=Path, metavar="FILE.toml", help="a settings file (dotted keys or tables)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments",
                     help="override one setting, e.g. --set mutation.rate=0.2 (repeatable)")
    run.add_argument("--time-budget", type=float, metavar="S", help="stop after S seconds of evolution")
    run.add_argument("--target", type=float, metavar="SCORE", help="stop when the champion scores this")
    run.add_argument("--out", type=Path, metavar="DIR", help="run folder (default runs/ENV_ID-seedN-TIME)")
    run.add_argument("--force", action="store_true", help="overwrite a run folder that already holds a run")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--resume", type=Path, metavar="RUN_DIR", help=(
        "continue a killed run from its last checkpoint (bit-identical to a run never stopped); settings given "
        "beside it must match the run's"))
    run.add_argument("--checkpoint-every", type=int, metavar="K", help=(
        "checkpoint every K generations (0: never; default: once a minute of work has passed), always at the "
        "start and at the end"))
    run.add_argument("--tensorboard", nargs="?", const="", metavar="DIR", help=(
        "also log each generation for TensorBoard, to DIR (default RUN_DIR/tensorboard; needs the tensorboard extra)"))
    _add_host_flags(run)
    run.add_argument("--devices", type=int, metavar="N", help=(
        "shard the population over the first N devices (default: all local devices, on a CPU one per core; N "
        "must divide the population, and the default uses the most devices that do)"))
    _add_cache_flag(run)

    ev = sub.add_parser("eval", help="evaluate a run's champion")
    ev.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--gym", action="store_true", help="also evaluate in Gymnasium's own env")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument("--video", type=Path, metavar="FILE.gif|FILE.mp4", help=(
        "also record the champion in Gymnasium's own renderer (implies --gym; needs the `video` extra)"))
    ev.add_argument("--video-episodes", type=int, default=1, metavar="N", help=(
        "episodes recorded, one after another (default 1; seeds SEED, SEED+1, ... as --gym's)"))
    _add_cache_flag(ev)

    pl = sub.add_parser("plot", help="draw a run's log (also of a run in progress or killed)")
    pl.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    pl.add_argument("--out", type=Path, metavar="FILE.png", help="the image (default RUN_DIR/log.png; .pdf, .svg too)")

    ex = sub.add_parser("experiment", help="rerun one of the paper's studies (or `list`), or vs-rl: the GA against "
                                           "PPO, DQN and A2C")
    ex.add_argument("name", metavar="NAME", help="a study name, `all`, `list`, or `vs-rl`")
    ex.add_argument("--seeds", type=int, default=5)
    ex.add_argument("--out", type=Path, default=Path("docs/experiments"), metavar="DIR")
    ex.add_argument("--env", metavar="ENV_ID", help="run the study on another env than the paper's")
    ex.add_argument("--preset", default="paper", help=(
        "the preset under every variant (default paper: the paper's algorithm; tuned: the env's tuned settings)"))
    ex.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments",
                    help="override a setting for every variant (repeatable)")
    ex.add_argument("--resume", action="store_true", help=(
        "finish a killed study: its finished programs, kept in DIR/NAME.partial/, are not run again"))
    from evojax_rl.baselines import METHODS

    ex.add_argument("--methods", default=",".join(METHODS), metavar="M1,M2,...", help=(
        "vs-rl only: the methods compared (default: all; ppo, dqn, a2c and jax-ppo need the `baselines` extra)"))
    _add_host_flags(ex)
    _add_cache_flag(ex)

    sw = sub.add_parser("sweep", help="run a grid or random sample of settings x seeds, batched", description=(
        "Sweep settings: every grid combination (and/or --samples random draws) x --seeds seeds, on top of the "
        "env's tuned preset, --preset, --config and --set. Settings that differ only in numbers run as one "
        "vmapped program; each other difference (pop, network, operator kinds, eval.*) is a program of its own."))
    sw.add_argument("env_id", metavar="ENV_ID", nargs="?", help="the env (optional with --resume)")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...", help=(
        "values of one setting, e.g. --grid mutation.rate=0.05,0.1,0.2 (repeatable: every combination)"))
    sw.add_argument("--sample", action="append", default=[], metavar="KEY=SPEC", help=(
        "draw a setting --samples times: KEY=log:LOW:HIGH, KEY=uniform:LOW:HIGH or KEY=choice:A,B (repeatable)"))
    sw.add_argument("--samples", type=int, metavar="N", help="random draws of the --sample keys")
    sw.add_argument("--seeds", type=int, metavar="N", help="seeds per setting: seed, seed+1, ... (default 5)")
    sw.add_argument("--file", type=Path, metavar="SWEEP.toml", help="[grid], [sample], seeds and samples")
    sw.add_argument("--preset", help="a named preset under every setting (see `evojax-rl presets`)")
    sw.add_argument("--config", type=Path, metavar="FILE.toml", help="a settings file under every setting")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments",
                    help="a base setting of every run, e.g. --set generations=20 (repeatable)")
    sw.add_argument("--out", type=Path, metavar="DIR", help="sweep folder (default runs/sweep-ENV_ID-TIME)")
    sw.add_argument("--resume", action="store_true", help=(
        "finish the sweep in --out DIR: skip its finished groups, run the rest (flags given must match it)"))
    sw.add_argument("--top", type=int, default=10, metavar="K", help="settings in the printed table (default 10)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_host_flags(sw)
    _add_cache_flag(sw)

    from evojax_rl.bench import PARTS

    be = sub.add_parser("bench", help="run the speed benchmarks against their baselines, writing the results")
    be.add_argument("names", nargs="*", metavar="NAME", help=f"parts to run: {', '.join(PARTS)} (default: all)")
    be.add_argument("--quick", action="store_true", help="small sizes: the whole suite within two minutes")
    be.add_argument("--out", type=Path, default=Path("benchmarks/results"),
                    help="results folder (default benchmarks/results): NAME.md, NAME.json, NAME.png")

    sub.add_parser("envs", help="list the environments")
    sub.add_parser("presets", help="list the presets")
    sub.add_parser("settings", help="list every setting: key, default, allowed values, meaning (Markdown)")
    return parser


def _flag_overrides(args) -> dict:
    pairs = {"pop": args.pop, "generations": args.generations, "episodes": args.episodes, "seed": args.seed,
             "termination.time_budget": args.time_budget, "termination.target": args.target}
    return {key: value for key, value in pairs.items() if value is not None}


def _progress(total: int, done: int, quiet: bool):
    """A tqdm bar (stderr) of `total` generations from generation `done` on, showing best/mean fitness and real
    env-steps/s, and what the run does between generations (the trainer's `status_fn` lines, such as a champion
    evaluation): `(bar, progress_fn, status_fn)`; no-ops with --quiet."""
    if quiet:
        return None, lambda g, m: None, lambda line: None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, unit="gen", file=sys.stderr, dynamic_ncols=True)
    last = [time.perf_counter(), {}]  # the time of the last call and the metrics it showed

    def update(generation, metrics):
        now = time.perf_counter()
        # The time since the last call includes the target check after that generation, if one ran: its `check_s`,
        # which the trainer adds to that generation's metrics after this bar has shown them.
        seconds = now - last[0] - last[1].get("check_s", 0.0)
        rate = metrics["real_steps"] / max(seconds, 1e-9)
        last[:] = [now, metrics]
        bar.set_description_str("", refresh=False)  # a status line holds until the next generation
        bar.set_postfix(best=f"{metrics['best']:.1f}", mean=f"{metrics['mean']:.1f}", steps_s=f"{rate:.3g}")
        bar.update(1)

    return bar, update, bar.set_description_str


def _platform(mesh) -> dict:
    """What the run ran on, for its summary: versions, CPU, devices and processes."""
    import jax

    return machine.describe([jax.devices()[0]] if mesh is None else list(mesh.devices.flat))


def _new_run(args):
    """(env_id, resolved settings, run folder) of a new run (the folder not created yet)."""
    from evojax_rl import settings

    if args.env_id is None:
        raise ValueError("ENV_ID: missing; name the env (see `evojax-rl envs`) or pass --resume RUN_DIR")
    resolved = settings.resolve(args.env_id, args.preset, args.config, tuple(args.assignments),
                                _flag_overrides(args))
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return args.env_id, resolved, args.out or Path("runs") / f"{args.env_id}-seed{resolved['seed']}-{stamp}"


def _resumed_run(args):
    """(env_id, the run's settings, run folder) of `--resume RUN_DIR`; settings named beside it must match."""
    from evojax_rl import checkpoint, settings

    out = args.resume
    if args.out is not None or args.force:
        raise ValueError("--resume: continues the run in RUN_DIR; --out and --force do not apply")
    if (out / "summary.json").is_file():
        raise ValueError(f"--resume: {str(out)!r} is a finished run (it has summary.json); nothing to resume")
    description = checkpoint.read_description(out)
    env_id, resolved = description["env_id"], description["settings"]
    if args.env_id is not None and args.env_id != env_id:
        raise ValueError(f"ENV_ID: {args.env_id!r} does not match the run in {str(out)!r}, which trains {env_id!r}")
    named = settings.explicit(env_id, args.preset, args.config, tuple(args.assignments), _flag_overrides(args))
    for key, value in named.items():
        if resolved.get(key) != value:
            raise ValueError(f"{key}: {value!r} does not match the run's {resolved.get(key)!r} ({str(out)!r}); "
                             "a resumed run keeps the settings it started with")
    return env_id, resolved, out


def _mesh(devices, pop: int):
    """The population's mesh for `--devices` (None: the default over all local devices)."""
    from evojax_rl.sharding import default_mesh, mesh_over

    if devices is None:
        return default_mesh(pop)
    import jax

    available = len(jax.devices())
    if not 1 <= devices <= available:
        raise ValueError(f"--devices: {devices} is out of range; allowed: 1 to {available} (the devices JAX sees; "
                         "on a CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N sets how many)")
    if pop % devices:
        raise ValueError(f"--devices: {devices} does not divide pop ({pop}); allowed: a divisor of the population")
    return mesh_over(devices)


def cmd_run(args) -> int:
    """`evojax-rl run`: evolves a policy (or resumes a run) and writes its run folder."""
    writer = _join_hosts(args)  # process 0 of a run of several processes writes the run folder; the others none
    import envs
    from evojax_rl import checkpoint, compile_cache, ga, run_dir, settings, trainer

    try:
        env_id, resolved, out = (_resumed_run if args.resume else _new_run)(args)
        env = envs.make(env_id)
        config, params, evaluation, termination = settings.build(resolved, env)
        if args.checkpoint_every is not None and args.checkpoint_every < 0:
            raise ValueError(f"--checkpoint-every: {args.checkpoint_every} is out of range; allowed: >= 0")
        mesh = _mesh(args.devices, config.pop_size)
        if args.tensorboard is not None:
            from evojax_rl.tensorboard_log import writer_class

            writer_class()  # a missing extra is bad input: said before anything is written
        snapshot = None
        if args.resume:
            import jax

            template = jax.eval_shape(lambda key: ga.init(key, config, params), jax.random.key(0))
            snapshot, _ = checkpoint.load(out, template)
        elif writer:
            out = run_dir.prepare(out, args.force)
    except ValueError as err:
        raise UsageError(str(err)) from None

    wall = time.perf_counter()
    cache_dir = compile_cache.enable(args.compile_cache)
    quiet = args.quiet or not writer
    if not quiet:
        resuming = f"resuming {out} at generation {len(snapshot.history)}; " if snapshot else ""
        print(f"evojax-rl: {resuming}compiling the generation and champion-evaluation programs "
              f"(compile cache: {cache_dir or 'off'})", file=sys.stderr, flush=True)
    done = len(snapshot.history) if snapshot else 0
    loggers = []
    if writer:
        checkpoint.discard_partial(out)
        if snapshot is None:
            run_dir.write_config(out, env_id, resolved)
        loggers.append(run_dir.LogWriter(out, snapshot.history if snapshot else ()))
    bar, progress, status = _progress(termination.generations, done, quiet)
    if args.tensorboard is not None and writer:
        from evojax_rl.tensorboard_log import TensorBoardLog

        loggers.append(TensorBoardLog(Path(args.tensorboard) if args.tensorboard else out / "tensorboard", done))

    def on_generation(generation, metrics):
        for logger in loggers:
            logger(generation, metrics)
        progress(generation, metrics)

    saver = checkpoint.Saver(out, {"env_id": env_id, "settings": resolved}, args.checkpoint_every,
                             saved_at=snapshot.run_s if snapshot else None)
    try:
        result = trainer.evolve(env, config, params, termination, evaluation=evaluation, seed=resolved["seed"],
                                progress_fn=on_generation, status_fn=status, init_state=snapshot, snapshot_fn=saver,
                                mesh=mesh)
    finally:
        for logger in loggers:
            logger.close()
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall
    if not writer:
        return 0
    run_dir.write_champion(out, env_id, config.policy, result.champion)
    summary = {
        "env_id": env_id,
        "seed": resolved["seed"],
        "generations_run": len(result.history),
        "resumed_at_generation": len(snapshot.history) if snapshot else None,
        "stop_reason": result.stop_reason,
        "best_training_fitness": max(m["best"] for m in result.history),
        "champion_mean_return": result.champion_score,
        "champion_std_return": result.champion_std,
        "eval_episodes": termination.eval_episodes,
        "eval_candidates": termination.candidates,
        "env_steps": result.env_steps,
        "computed_steps": int(sum(m["computed_steps"] for m in result.history)),
        "compile_s": round(result.compile_s, 3),
        "compile_cache": result.compile_cache,
        "compile_cache_dir": None if cache_dir is None else str(cache_dir),
        "run_s": round(result.run_s, 3),
        "check_s": round(result.check_s, 3),
        "wall_s": round(wall, 3),
        "env_steps_per_s": round(result.env_steps / max(result.run_s, 1e-9), 1),
        "platform": _platform(mesh),
    }
    run_dir.write_summary(out, summary)
    print(f"{env_id}: champion {result.champion_score:.2f} ± {result.champion_std:.2f} over "
          f"{termination.eval_episodes} episodes after {len(result.history)} generations ({result.stop_reason}); "
          f"{result.env_steps:,} env steps; compile {result.compile_s:.1f} s, run {result.run_s:.1f} s; {out}")
    return 0


def cmd_eval(args) -> int:
    """`evojax-rl eval`: scores a run's champion in the JAX env, optionally in Gymnasium and on video."""
    from evojax_rl import run_dir

    args.gym = args.gym or args.video is not None  # the video is Gymnasium's rendering, so it is scored there too
    try:
        env_id, spec, genome = run_dir.load_champion(args.run_dir)
        if args.episodes < 1:
            raise ValueError(f"--episodes: {args.episodes} is out of range; allowed: >= 1")
        if args.video is not None:
            from evojax_rl import video

            video.check(args.video)
            if args.video_episodes < 1:
                raise ValueError(f"--video-episodes: {args.video_episodes} is out of range; allowed: >= 1")
        import envs

        env = envs.make(env_id)
        if args.gym:
            import gymnasium

            if env_id not in gymnasium.registry:
                raise ValueError(f"--gym: {env_id!r} has no Gymnasium env to score it in; allowed for: "
                                 f"{', '.join(envs.registered())}")
    except ValueError as err:
        raise UsageError(str(err)) from None
    import jax
    import numpy as np

    from jax.sharding import NamedSharding, PartitionSpec

    from evojax_rl import compile_cache, program_store, settings
    from evojax_rl.rollout import spread_returns
    from evojax_rl.sharding import mesh_over

    compile_cache.enable(args.compile_cache)
    tuned = settings.resolve(env_id)  # the env's tuned evaluation schedule: it changes no result, only the speed
    devices = min(len(jax.devices()), args.episodes)
    mesh = mesh_over(devices) if devices > 1 else None  # the episodes split over every device
    chunk, skip_done = tuned["eval.chunk"], tuned["eval.skip_done"]
    print(f"evojax-rl: compiling and playing {args.episodes} episodes of the champion on {devices} device(s)",
          file=sys.stderr, flush=True)
    inputs = (jax.random.key(args.seed), jax.numpy.asarray(genome))
    closed_over = None if program_store.env_name(env) is None else (
        env_id, spec, args.episodes, chunk, skip_done, repr(mesh))
    placed = {} if mesh is None else {"in_shardings": NamedSharding(mesh, PartitionSpec())}
    run = program_store.lower(
        "eval-returns", lambda k, g: spread_returns(k, g, env, spec, args.episodes, chunk=chunk,
                                                    skip_done=skip_done, mesh=mesh),
        inputs, closed_over, **placed).compile()
    jax_returns = np.asarray(run(*inputs))
    results = [{"env_id": env_id, "backend": "jax", "episodes": args.episodes,
                "mean_return": float(jax_returns.mean()), "std_return": float(jax_returns.std())}]
    if args.gym:
        from evojax_rl.deploy import gym_returns

        gym = gym_returns(env_id, spec, genome, args.episodes, args.seed)
        results.append({"env_id": env_id, "backend": "gymnasium", "episodes": args.episodes,
                        "mean_return": float(gym.mean()), "std_return": float(gym.std())})
    if args.video is not None:
        played, fps = video.record(args.video, env_id, spec, genome, args.video_episodes, args.seed)
        print(f"evojax-rl: wrote {args.video}: {len(played)} episode(s), {sum(n + 1 for _, n in played)} frames "
              f"at {fps:g} fps, returns {', '.join(f'{r:.2f}' for r, _ in played)}", file=sys.stderr)
    if args.json:
        top = dict(results[-1])
        if args.gym:
            top["jax"] = {k: results[0][k] for k in ("mean_return", "std_return")}
        print(json.dumps(top))
    else:
        for r in results:
            print(f"{r['env_id']} [{r['backend']}]: {r['mean_return']:.2f} ± {r['std_return']:.2f} "
                  f"over {r['episodes']} episodes")
    return 0


def cmd_plot(args) -> int:
    """`evojax-rl plot`: draws a run's log to a PNG."""
    from evojax_rl import plots

    try:
        out, generations = plots.plot_run(args.run_dir, args.out)
    except ValueError as err:
        raise UsageError(str(err)) from None
    print(f"{out}: {generations} generations")
    return 0


def cmd_experiment(args) -> int:
    """`evojax-rl experiment`: reruns one of the paper's studies (or lists them), or the comparison with RL."""
    if args.name == "vs-rl":
        return _vs_rl(args)
    writer = _join_hosts(args)  # a study's runs spread over every process's devices; process 0 writes
    from evojax_rl import settings
    from evojax_rl.experiments import STUDIES

    if args.name == "list":
        for study in STUDIES.values():
            print(f"{study.name:14s} {study.figure:10s} {study.env_id:16s} {len(study.variants)} variants")
        print(f"{'vs-rl':14s} {'Fig. 9':10s} {'(3 envs)':16s} the GA against PPO, DQN and A2C")
        return 0
    names = list(STUDIES) if args.name == "all" else [args.name]
    try:
        for name in names:
            if name not in STUDIES:
                raise ValueError(f"NAME: unknown study {name!r}; allowed: list, all, {', '.join(STUDIES)}")
        if args.seeds < 1:
            raise ValueError(f"--seeds: {args.seeds} is out of range; allowed: >= 1")
        overrides = dict(settings.parse_assignment(text) for text in args.assignments)
        settings.load_preset(args.preset, args.env or STUDIES[names[0]].env_id)  # an unknown name: one line
        if args.env:
            import envs

            envs.make(args.env)
        _check_kept_programs(args, names)
    except ValueError as err:
        raise UsageError(str(err)) from None
    from evojax_rl import compile_cache
    from evojax_rl.experiments import report, resume, runner

    compile_cache.enable(args.compile_cache)
    if writer:
        args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        study = STUDIES[name]
        keep = resume.folder(args.out, name) if writer else None
        result = runner.run_study(study, args.seeds, args.env, overrides, args.preset,
                                  lambda line: print(f"evojax-rl: {line}", file=sys.stderr, flush=True),
                                  keep=keep, resume=args.resume)
        if not writer:
            continue
        report.write_csv(args.out / f"{name}.csv", result)
        report.write_plot(args.out / f"{name}.png", study, result)
        report.write_summary(args.out / f"{name}.md", study, result, args.seeds)
        shutil.rmtree(keep, ignore_errors=True)  # the results are written: the kept programs are done with
        panels, rows = report.summary_table(study, result)
        best = max(rows, key=lambda row: row[1][0][0])
        print(f"{name}: {len(rows)} variants x {args.seeds} seeds on {result['env_id']} in {result['seconds']:.0f} s; "
              f"highest final {panels[0]}: {best[0]} ({best[1][0][0]:.3g}); {args.out / name}.md")
    return 0


def _check_kept_programs(args, names: list[str]) -> None:
    """ValueError where a study would overwrite the programs a killed run of it kept (without `--resume`), or
    where `--resume` cannot work (a study of several processes: each would need the writer's files)."""
    import jax

    from evojax_rl.experiments import resume

    if args.resume and jax.process_count() > 1:
        raise ValueError("--resume: a study of several processes cannot resume; allowed: one process")
    for name in names:
        where = resume.folder(args.out, name)
        if not args.resume and resume.holds_programs(where):
            raise ValueError(f"--out: {str(where)!r} holds the finished programs of a killed run of {name}; "
                             "allowed: --resume to finish it, or remove that folder to start again")


def _vs_rl(args) -> int:
    """`evojax-rl experiment vs-rl`: trains the methods one after another, in this process, and writes the
    comparison."""
    from evojax_rl import baselines
    from evojax_rl.experiments import vs_rl

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    try:
        if not methods:
            raise ValueError(f"--methods: {args.methods!r} names no method; allowed: {', '.join(baselines.METHODS)}")
        baselines.check_methods(methods)
        if args.env and args.env not in vs_rl.ENVS:
            raise ValueError(f"--env: {args.env!r} is not allowed for vs-rl; allowed: {', '.join(vs_rl.ENVS)}")
        if args.seeds < 1:
            raise ValueError(f"--seeds: {args.seeds} is out of range; allowed: >= 1")
        if args.assignments:
            raise ValueError("--set: not allowed for vs-rl (every method runs with its own tuned settings)")
        if args.preset != "paper":
            raise ValueError(f"--preset: {args.preset!r} is not allowed for vs-rl (every method runs with its own "
                             "tuned settings)")
        if args.coordinator or args.num_processes or args.process_id is not None:
            raise ValueError("--coordinator, --num-processes, --process-id: not allowed for vs-rl (its methods run "
                             "one after another in one process)")
    except ValueError as err:
        raise UsageError(str(err)) from None
    from evojax_rl import compile_cache

    compile_cache.enable(args.compile_cache)
    curves = vs_rl.run(args.out, methods, (args.env,) if args.env else vs_rl.ENVS, args.seeds)
    import jax

    command = (f"evojax-rl experiment vs-rl --methods {','.join(methods)} --seeds {args.seeds}"
               + (f" --env {args.env}" if args.env else ""))
    vs_rl.write_csv(args.out / "vs-rl.csv", curves)
    vs_rl.write_summary(args.out / "vs-rl.md", curves, command, machine.describe(jax.devices())["summary"])
    vs_rl.write_plot(args.out / "vs-rl.png", curves)
    print(f"vs-rl: {len(curves)} runs; {args.out / 'vs-rl'}.md")
    return 0


def cmd_sweep(args) -> int:
    """`evojax-rl sweep`: runs a grid or random sample of settings x seeds as batched programs."""
    writer = _join_hosts(args)  # a sweep's runs spread over every process's devices; process 0 writes
    from evojax_rl import sweep

    try:
        if args.top < 1:
            raise ValueError(f"--top: {args.top} is out of range; allowed: >= 1")
        job = sweep.prepare(args.env_id, grid=args.grid, sample=args.sample, samples=args.samples, seeds=args.seeds,
                            file=args.file, preset=args.preset, config=args.config, assignments=args.assignments,
                            out=args.out, resume=args.resume, writer=writer)
    except ValueError as err:
        raise UsageError(str(err)) from None
    from evojax_rl import compile_cache

    compile_cache.enable(args.compile_cache)
    outcome = sweep.execute(job, quiet=args.quiet or not writer, top=args.top, write=writer)
    if writer:
        print(outcome.text)
    return 0


def cmd_bench(args) -> int:
    """`evojax-rl bench`: runs benchmark parts and writes each one's markdown, JSON and PNG."""
    from evojax_rl import bench

    for name in args.names:
        if name not in bench.PARTS:
            raise UsageError(f"NAME: {name!r} is not allowed; allowed: {', '.join(bench.PARTS)}")
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out: {args.out} is not allowed; allowed: a folder")
    for name in args.names or bench.PARTS:
        print(f"bench {name}{' (quick)' if args.quick else ''}: measuring ...", flush=True)
        report = bench.run(name, args.quick)
        print("\n".join(report.table()))
        paths = bench.write(report, args.out, args.quick)
        print(f"wrote {', '.join(str(p) for p in paths)}", flush=True)
    return 0


def cmd_envs(args) -> int:
    """`evojax-rl envs`: lists the tasks."""
    import envs
    from envs import brax_bridge

    for env_id in envs.registered():
        env = envs.make(env_id)
        space = env.action_space
        action = (f"{space.n} discrete actions" if env.discrete
                  else f"continuous [{space.dim}] in [{space.low}, {space.high}]")
        print(f"{env_id:28s} obs [{env.obs_size}], {action}, time limit {env.time_limit}, "
              f"solved at {env.reward_threshold:g}")
    try:
        names = ", ".join(brax_bridge.names())
    except ValueError:
        names = 'install the brax extra: pip install "evojax-rl[brax]"'
    print(f"{brax_bridge.PREFIX + 'NAME':28s} a Brax task ({brax_bridge.DEFAULT_BACKEND} backend; "
          f"{brax_bridge.PREFIX}NAME@BACKEND for another): {names}")
    return 0


def cmd_presets(args) -> int:
    """`evojax-rl presets`: lists the presets."""
    from evojax_rl import settings

    for name, description in settings.presets().items():
        print(f"{name:8s} {description}")
    return 0


def cmd_settings(args) -> int:
    """`evojax-rl settings`: prints every setting as a Markdown table."""
    from evojax_rl import settings

    print(settings.markdown_table())
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs the command line on `argv` (default `sys.argv[1:]`); returns the exit status (2: bad input)."""
    commands = {"run": cmd_run, "eval": cmd_eval, "plot": cmd_plot, "experiment": cmd_experiment, "sweep": cmd_sweep,
                "bench": cmd_bench, "envs": cmd_envs, "presets": cmd_presets, "settings": cmd_settings}
    machine.use_xla_cpu_flags()  # before anything imports jax (building the parser lists the presets)
    try:
        args = _parser().parse_args(argv)
        return commands[args.command](args)
    except UsageError as err:
        message = str(err)
        print(message if message.startswith("evojax-rl") else f"evojax-rl: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
