"""`evojax-rl sweep ENV_ID`: the user's own grid or random sample of settings x seeds, batched like the paper's
studies (settings that differ only in numbers run as one vmapped program of whole runs).

    from evojax_rl import sweep
    job = sweep.prepare("CartPole-v1", grid=["mutation.rate=0.05,0.1", "pop=256,1024"], seeds=3, out=Path("s"))
    print(sweep.execute(job).text)

`plan` checks what to run, `run` runs it group by group and writes the folder, `report` summarises it.
"""

from evojax_rl.sweep.run import Outcome, Sweep, execute, prepare

__all__ = ["Outcome", "Sweep", "execute", "prepare"]
