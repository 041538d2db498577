"""Recording an episode: who acts, who labels, what to render (the job collection and DAgger run in workers)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexvil.data.episode import Episode
from dexvil.sim.env import VisualHandEnv
from dexvil.sim.rollout import Policy


@dataclass(frozen=True)
class RecordSpec:
    """What a recording worker needs: who acts, who labels, what to render.

    At each step the labeller's action is executed with probability `beta`,
    otherwise the actor's (DAgger's per-step mixture; beta=1 is pure expert
    data). The label is recorded at every step, whoever acted; the actor acts
    at every step too (its action unused where the labeller's is executed).
    """

    actor: Policy
    labeller: Policy
    cameras: tuple[str, ...]
    action_noise: float = 0.0
    beta: float = 1.0
    source: str = "expert"


def record_episode(env: VisualHandEnv, spec: RecordSpec, seed: int) -> Episode:
    """Roll out `spec.actor` from `env.reset(seed=seed)`, labelling every state with `spec.labeller`.

    The env's camera is `spec.cameras[0]`; other cameras are rendered from the
    same state. The mixture's coin flips and the action noise (σ, in the
    normalised [-1, 1] action units) come from a generator seeded with `seed`,
    so an episode is fully determined by it and the policies.
    """
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    spec.actor.reset()
    spec.labeller.reset()
    rows: dict[str, list] = {key: [] for key in ("actions", "executed", "states", "proprio", "touch", "expert")}
    images: dict[str, list] = {camera: [] for camera in spec.cameras}
    rewards, dones, success = [], [], []
    done = False
    while not done:
        full_obs = {**obs, "state": info["state"]}
        label = spec.labeller.act(full_obs)
        # The actor sees every step, whoever acts: a student that plans chunks keeps its plan in step.
        own = label if spec.actor is spec.labeller else spec.actor.act(full_obs)
        expert_acts = spec.beta >= 1.0 or rng.random() < spec.beta
        action = label if expert_acts else own
        if spec.action_noise:
            action = action + spec.action_noise * rng.standard_normal(action.shape).astype(np.float32)
        rows["actions"].append(label)
        rows["executed"].append(action)
        rows["states"].append(env.get_sim_state())
        rows["proprio"].append(obs["proprio"])
        rows["touch"].append(obs["touch"])
        rows["expert"].append(info["state"])
        images[spec.cameras[0]].append(obs["rgb"][-1])
        for camera in spec.cameras[1:]:
            images[camera].append(env.render_frame(camera))
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        rewards.append(reward)
        dones.append(done)
        success.append(info["success"])
    return Episode(
        seed=seed,
        actions=np.asarray(rows["actions"], np.float32),
        executed_actions=np.asarray(rows["executed"], np.float32),
        states=np.asarray(rows["states"], np.float64),
        images={camera: np.asarray(frames, np.uint8) for camera, frames in images.items()},
        proprio=np.asarray(rows["proprio"], np.float32),
        touch=np.asarray(rows["touch"], np.float32),
        expert_state=np.asarray(rows["expert"], np.float64),
        rewards=np.asarray(rewards, np.float32),
        dones=np.asarray(dones, np.uint8),
        success=np.asarray(success, bool),
        episode_success=bool(info["episode_success"]),
        goal_achieved_steps=int(info["goal_achieved_steps"]),
        attrs={"source": spec.source, "action_noise": spec.action_noise, "beta": spec.beta},
    )
