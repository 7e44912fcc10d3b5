"""The batched SharedControl-v1: N environments stepped by one compiled kernel call."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from shared_env.assembly import RewardFn, assemble
from shared_env.config import EnvConfig
from shared_env.filters import SafetyFilter
from shared_env.scenarios import Scenario, make_scenario
from shared_env.sim.actions import validate_actions
from shared_env.sim.layout import ObservationSpec
from shared_env.sim.schedule import PARALLEL_MIN_ENVS, ThreadChoice
from shared_env.sim.state import KernelState

__all__ = ["PARALLEL_MIN_ENVS", "SharedControlVectorEnv"]


#: The autoreset modes the vector env implements (gymnasium's DISABLED is not one of them).
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    try:
        mode = AutoresetMode(value)
    except ValueError:
        mode = None
    if mode not in AUTORESET_MODES:
        known = [m.value for m in AUTORESET_MODES]
        raise ValueError(f"autoreset_mode={value!r} is invalid: choose from {known}")
    return mode


def _is_seed(value: Any) -> bool:
    """An int >= 0 (a NumPy integer too, not a bool): what gymnasium's seeding takes."""
    return (
        isinstance(value, (int, np.integer))
        and not isinstance(value, (bool, np.bool_))
        and value >= 0
    )


class SharedControlVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~shared_env.env.SharedControlEnv` in one kernel call.

    Environment i seeded with ``seed + i`` follows exactly the trajectory of a single env reset
    with that seed (the same episode generator and noise stream), including across autoresets.

    Args:
        num_envs: number of environments.
        scenario, filter, config, reward: as for :class:`SharedControlEnv`.
        render_mode: only None (render single envs to look at episodes).
        max_episode_steps: sets ``config.max_steps``; a different ``max_steps`` in ``config``
            raises ConfigError (one episode length, see ``resolve_episode_length``).
        autoreset_mode: gymnasium's ``AutoresetMode`` (or its value): NEXT_STEP (default; the
            step after an episode ends resets that env and ignores its action) or SAME_STEP (the
            env resets within the ending step; the last observation and info are in
            ``info["final_obs"]`` and ``info["final_info"]``, as stable-baselines3 expects).
            ``gymnasium.make_vec`` rejects ``vector_kwargs`` for a vector entry point, so pass it
            as a keyword: ``make_vec(id, num_envs=8, vectorization_mode="vector_entry_point",
            autoreset_mode="SameStep")``.
        parallel: True steps the envs on several threads (as many as numba's thread count,
            ``NUMBA_NUM_THREADS``, at most the usable cores; :mod:`shared_env.sim.threads`),
            False on the calling thread. None (default): serial below PARALLEL_MIN_ENVS envs or
            with one such thread; otherwise each step runs the way that has been
            faster lately, measured as the env runs (:class:`shared_env.sim.schedule.ThreadChoice`),
            so other processes on the cores do not stall it. Results are identical either way.

    The arrays returned by :meth:`step` and :meth:`reset` are the caller's: later steps do not
    write into them. The info dict is a ``dict`` whose entries are built from a snapshot of the
    step when first read (:class:`shared_env.sim.batch_info.BatchInfo`); its ``_key`` masks over
    every env are one read-only array of True shared by all steps.
    """

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Scenario = "paper-room",
        filter: str | SafetyFilter = "harmonic",  # noqa: A002 - the documented keyword
        config: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        reward: str | RewardFn | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        parallel: bool | None = None,
    ) -> None:
        integer = isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool)
        if not integer or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is invalid: must be an integer >= 1")
        num_envs = int(num_envs)
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid for the vector env: render a single env"
            )
        if parallel is not None and not isinstance(parallel, (bool, np.bool_)):
            raise ValueError(f"parallel={parallel!r} is invalid: expected True, False or None")
        parts = assemble(
            scenario, filter, config, reward, "SharedControlVectorEnv", max_episode_steps
        )
        self.config = parts.config
        self.reward_fn = parts.reward_fn
        self.scenario = parts.scenario
        self.safety_filter = parts.safety_filter
        #: Named slices of one env's observation (``env.obs_spec.target_bearing``).
        self.obs_spec: ObservationSpec = parts.obs_spec
        self.num_envs = num_envs
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {
            "autoreset_mode": self.autoreset_mode,
            "render_modes": [],
            "render_fps": 1.0 / self.config.dt,
        }
        self.render_mode = None
        self.single_action_space = parts.action_space
        self.single_observation_space = parts.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.state = KernelState(num_envs, self.config, self.safety_filter, self.scenario)
        #: The ``parallel`` argument; ``self.threads.parallel`` is the way of the next step.
        self.parallel = parallel
        self.threads = ThreadChoice(num_envs, parallel)
        self._seeded = [False] * num_envs
        self._started = False
        #: The checked actions of the step under way, as the kernel reads them.
        self._actions = np.zeros(num_envs)

    # --- episodes ---------------------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs, or those in ``options["reset_mask"]``; env i gets seed ``seed + i``.

        The first reset resets every env (none has an episode yet), whatever the mask.

        Options (applied to every env reset): ``scenario`` (kept for later episodes), ``start``
        and ``target`` (this episode only), ``reset_mask``.
        """
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, dtype=bool)), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"reset_mask shape {mask.shape} is invalid: expected ({self.num_envs},)"
            )
        if not self._started:  # the first reset starts every env, whatever the mask
            mask = np.ones(self.num_envs, dtype=bool)
        scenario = make_scenario(options.pop("scenario")) if "scenario" in options else None
        start = options.pop("start", None)
        target = options.pop("target", None)
        if options:
            raise ValueError(
                f"reset options {sorted(options)} are invalid: known options are "
                "'scenario', 'start', 'target', 'reset_mask'"
            )
        seeds = self._seeds(seed)
        for i in np.flatnonzero(mask):
            i = int(i)
            if seeds[i] is not None or not self._seeded[i]:
                generator, _ = seeding.np_random(seeds[i])
                self.state.seed(i, generator)
                self._seeded[i] = True
            if scenario is not None:
                self.state.write_spec(i, scenario)
            self.state.reset(i, start, target)
        self.state.done[mask] = 0
        self._started = True
        self.state.reclaim()  # the rows not reset: the state's values, not the caller's array
        return self.state.obs.copy(), self.state.infos()

    def _seeds(self, seed: Any) -> list[int | None]:
        """One seed (an int >= 0, or None) per env from ``reset``'s ``seed``, every entry checked
        before any env is reset."""
        if isinstance(seed, np.ndarray):
            seed = seed.tolist()
        if seed is None:
            return [None] * self.num_envs
        if _is_seed(seed):
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence):
            raise ValueError(
                f"seed={seed!r} is invalid: expected an int >= 0, a sequence of "
                f"{self.num_envs} such ints or None, or None"
            )
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed has {len(seeds)} entries: expected {self.num_envs}")
        for k, entry in enumerate(seeds):
            if entry is not None and not _is_seed(entry):
                raise ValueError(f"seed[{k}]={entry!r} is invalid: expected an int >= 0 or None")
        return [None if entry is None else int(entry) for entry in seeds]

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("SharedControlVectorEnv: call reset() before step()")
        actions = validate_actions(actions, self.num_envs, self._actions)
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        state = self.state
        # NEXT_STEP: the envs that ended at the last step are reset by this one, not stepped.
        resetting = None if same_step or self.reward_fn is None else state.done != 0
        returns = state.new_returns()
        self.threads.step(state, actions, same_step, returns)
        ended = same_step and np.count_nonzero(state.done) > 0
        done = state.done != 0 if ended else None
        rewards = returns.rewards if self.reward_fn is None else self._rewards(done, resetting)
        infos = state.step_infos(returns)
        if ended:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = state.final_obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done
            infos["final_info"] = state.infos(state.final_outputs, state.final_fstate, done)
            infos["_final_info"] = done
        return returns.obs, rewards, returns.terminated, returns.truncated, infos

    def _rewards(self, final: np.ndarray | None, resetting: np.ndarray | None) -> np.ndarray:
        """``reward_fn`` of every env's info; for the envs in ``final``, of their ended episode;
        0 for the envs in ``resetting``, whose step was a NEXT_STEP reset (as the built-in
        reward, and without a call: no transition happened)."""
        rewards = np.empty(self.num_envs)
        for i in range(self.num_envs):
            if resetting is not None and resetting[i]:
                rewards[i] = 0.0
                continue
            use_final = final is not None and final[i]
            info = self.state.info(i, final=use_final)
            rewards[i] = float(self.reward_fn(info))
        return rewards
