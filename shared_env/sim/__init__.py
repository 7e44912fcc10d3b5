"""The simulation runtime: compile decorators, the declarative data layout, the per-env step
kernel and the Python view of its state (:class:`~shared_env.sim.state.KernelState`).
"""
