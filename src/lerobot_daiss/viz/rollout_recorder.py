"""One ``.rrd`` per evaluation episode: the DAISS view of a policy's rollout in LeRobot's
evaluation loop, the action chunk it predicted drawn ahead of the tools, the safety events,
and why the episode ended.

`record_rollouts` runs LeRobot's ``lerobot_eval.rollout`` (which offers no per-step hook) on
a `RolloutRecorder` around the vector env, with `PredictedChunks` on the policy, for as long
as it is open; ``daiss-eval --daiss.rrd_dir=DIR`` opens it around ``eval_main``. Episode *i*
of the evaluation (``episode_ix`` in ``daiss_eval_episodes.csv``) is ``DIR/episode_<i>.rrd``;
its timelines are the step (``frame_index``) and the simulated time (``timestamp``).
"""

from __future__ import annotations

import contextlib
import inspect
import logging
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import rerun as rr

from lerobot_daiss import features
from lerobot_daiss.viz import entities
from lerobot_daiss.viz.episode_recording import EpisodeRecording
from lerobot_daiss.viz.scene import SceneGeometry

logger = logging.getLogger(__name__)

APPLICATION_ID = "daiss-eval"
OBS_STATE = "observation.state"
"""LeRobot's key of the state vector in the vector env's (canonical) observations."""
NO_CHUNK_NOTE = (
    "the policy predicted no action chunk through predict_action_chunk: "
    "only the executed action is drawn"
)


class PredictedChunks:
    """The action chunks ``policy`` predicts, as the env receives actions, until `remove`.

    Wraps the policy's ``predict_action_chunk``, which ACT, PhaseACT, Diffusion, π0 and most
    LeRobot policies call from ``select_action`` when their action queue runs dry (every step
    with temporal ensembling). ``to_actions`` maps a normalized chunk ``(B, T, D)`` to env
    actions: the policy's post-processor, then the env's. It runs right after the prediction,
    so a relative-action policy's chunk is anchored on the state the pre-processor just
    cached, as its actions are.
    """

    def __init__(self, policy, to_actions: Callable[[Any], Any]):
        self.predicted_any = False
        """Whether the policy has predicted a chunk since `__init__`."""
        self._policy = policy
        self._latest: np.ndarray | None = None
        predict = policy.predict_action_chunk

        def predict_and_keep(*args, **kwargs):
            chunk = predict(*args, **kwargs)
            if getattr(chunk, "ndim", 0) == 3:
                self._latest = np.asarray(to_actions(chunk).cpu(), dtype=float)
                self.predicted_any = True
            return chunk

        policy.predict_action_chunk = predict_and_keep

    def take(self) -> np.ndarray | None:
        """The chunk predicted since the last call, or None: ``(B, T, 14)`` env actions (the
        tool-tip targets, each arm in its base frame, m and scalar-first quaternions)."""
        latest, self._latest = self._latest, None
        return latest

    def remove(self) -> None:
        """Give the policy its own ``predict_action_chunk`` back."""
        del self._policy.predict_action_chunk


def simulations(env: gym.vector.VectorEnv) -> list:
    """The `DaissSimulation` of each sub-env of LeRobot's ``LocalVectorEnv``, in batch order,
    once it has been reset. LeRobot exposes no handle on its sub-envs but ``_envs``; they must
    run in this process."""
    sub_envs = getattr(env.unwrapped, "_envs", [])
    sims = [getattr(getattr(sub_env, "unwrapped", None), "sim", None) for sub_env in sub_envs]
    if len(sims) != env.num_envs or any(sim is None for sim in sims):
        raise RuntimeError(
            "writing .rrd files needs the DAISS envs in this process: --eval.use_async_envs=false"
        )
    return sims


class RolloutRecorder(gym.vector.VectorWrapper):
    """LeRobot's vector env of the DAISS env, writing each episode it runs to
    ``rrd_dir/episode_<i>.rrd``.

    From a `reset` on, sub-env *j* runs episode ``first_episode + j``; episodes from
    ``n_episodes`` on are not written (LeRobot runs whole batches and drops the surplus).
    Every `step` logs, for each episode still running, one frame: the observation the action
    was chosen on (state and images), the action, the chunk `chunks` saw predicted for it, and
    the safety counters of ``info["metrics"]`` after the step. An episode ends at its done step,
    or at `close_episodes`, with ``outcome(metrics)`` (its ``info["metrics"]`` then).
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        rrd_dir: Path,
        first_episode: int,
        n_episodes: int,
        chunks: PredictedChunks,
        outcome: Callable[[Mapping[str, float]], str],
    ):
        super().__init__(env)
        self.rrd_dir = Path(rrd_dir)
        self.first_episode = first_episode
        self.n_episodes = n_episodes
        self.chunks = chunks
        self.outcome = outcome
        self.fps = float(env.metadata["render_fps"])
        self.episodes: dict[int, EpisodeRecording] = {}
        """Open recordings by sub-env."""
        self._observation: dict[str, np.ndarray] = {}
        self._image_keys: dict[str, str] = {}
        """The observation's key of each camera it has."""
        self._metrics: Mapping[str, np.ndarray] = {}
        self._steps = 0

    def call(self, name: str, *args, **kwargs):
        return self.env.call(name, *args, **kwargs)

    def get_attr(self, name: str):
        return self.env.get_attr(name)

    def reset(self, *, seed=None, options=None):
        self.close_episodes()
        observation, info = self.env.reset(seed=seed, options=options)
        seeds = (
            [seed + j for j in range(self.num_envs)]
            if isinstance(seed, int)
            else list(seed or [None] * self.num_envs)
        )
        keys = {camera: features.image_feature_key(camera) for camera in features.IMAGE_KEYS}
        self._image_keys = {camera: key for camera, key in keys.items() if key in observation}
        self.rrd_dir.mkdir(parents=True, exist_ok=True)
        for j, sim in enumerate(simulations(self.env)):
            episode = self.first_episode + j
            if episode >= self.n_episodes:
                continue
            self.episodes[j] = EpisodeRecording(
                APPLICATION_ID,
                f"episode {episode}, seed {seeds[j]}",
                [rr.FileSink(self.rrd_dir / f"episode_{episode}.rrd")],
                SceneGeometry.from_simulation(sim),
                list(self._image_keys),
                self.fps,
            )
        self._observation, self._metrics, self._steps = observation, info.get("metrics", {}), 0
        return observation, info

    def step(self, actions):
        observation, reward, terminated, truncated, info = self.env.step(actions)
        chunk = self.chunks.take()
        self._metrics = info.get("metrics", {})
        counters = [name for name in entities.SAFETY_COUNTERS if name in self._metrics]
        for j, episode in list(self.episodes.items()):
            state = self._observation[OBS_STATE][j]
            images = {camera: self._observation[key][j] for camera, key in self._image_keys.items()}
            view = episode.view
            view.log_frame(self._steps, self._steps / self.fps, state, actions[j], images)
            if chunk is not None:
                view.log_chunk(chunk[j])
            elif self._steps == 0 and not self.chunks.predicted_any:
                view.log_note(NO_CHUNK_NOTE)
            view.log_safety_counts({name: self._metrics[name][j] for name in counters})
            if terminated[j] or truncated[j]:
                self._end(j)
        self._observation = observation
        self._steps += 1
        return observation, reward, terminated, truncated, info

    def close_episodes(self) -> None:
        """End the episodes still running with their outcome so far (LeRobot's loop stopped
        them at ``--eval.max_episode_steps``, or failed)."""
        for j in list(self.episodes):
            self._end(j)

    def _end(self, j: int) -> None:
        """Close sub-env ``j``'s recording, with its outcome once it has run a step."""
        metrics = {name: float(values[j]) for name, values in self._metrics.items()}
        episode = self.episodes.pop(j)
        if metrics:
            episode.view.log_outcome(self.outcome(metrics), bool(metrics.get("success")))
        episode.close()


@contextlib.contextmanager
def record_rollouts(
    rrd_dir: Path, n_episodes: int, outcome: Callable[[Mapping[str, float]], str]
) -> Iterator[None]:
    """While open, every ``lerobot_eval.rollout`` call (one per batch of episodes) runs on a
    `RolloutRecorder` with `PredictedChunks` on its policy: episodes ``0 … n_episodes - 1`` of
    the evaluation are written to ``rrd_dir``, each ending with ``outcome(metrics)``."""
    from lerobot.scripts import lerobot_eval
    from lerobot.utils.constants import ACTION

    run_rollout = lerobot_eval.rollout
    signature = inspect.signature(run_rollout)
    next_episode = 0

    def recorded_rollout(*args, **kwargs):
        nonlocal next_episode
        call = signature.bind(*args, **kwargs)
        env, policy = call.arguments["env"], call.arguments["policy"]
        postprocessor = call.arguments["postprocessor"]
        env_postprocessor = call.arguments["env_postprocessor"]
        chunks = PredictedChunks(
            policy, lambda chunk: env_postprocessor({ACTION: postprocessor(chunk)})[ACTION]
        )
        recorder = RolloutRecorder(env, rrd_dir, next_episode, n_episodes, chunks, outcome)
        call.arguments["env"] = recorder
        try:
            return run_rollout(*call.args, **call.kwargs)
        finally:
            recorder.close_episodes()
            chunks.remove()
            if not chunks.predicted_any:
                logger.warning("%s: %s", rrd_dir, NO_CHUNK_NOTE)
            next_episode += env.num_envs

    lerobot_eval.rollout = recorded_rollout
    try:
        yield
    finally:
        lerobot_eval.rollout = run_rollout
