"""Tools that check the JAX envs against Gymnasium, shared by tests/ and benchmarks/; not used at runtime.

Nothing in `envs` outside this subpackage (nor `evojax_rl`) imports it. Gymnasium and Box2D are imported lazily,
inside the functions that need them, so importing a module here does not require them.

Modules: `lunar_lander_gym` (bridges to a live Gymnasium LunarLander: its random draws, its Box2D state as a JAX
`State`, whole Gymnasium episodes), `lunar_lander_heuristic` (Gymnasium's built-in LunarLander controller in JAX),
`lunar_lander_replay` (whole JAX episodes of a policy in lockstep, replaying given draws, with Gymnasium's outcome
codes).
"""
