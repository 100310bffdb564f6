"""State-based Diffusion Policy (Chi et al. 2023) on LeRobot's own ``DiffusionPolicy``, shared by the
``diffusion-policy`` (true actions) and ``diffusion-policy-ifo`` (inferred actions) submissions.

A 1-D conditional U-Net denoises a chunk of ``horizon`` future actions, conditioned (FiLM) on the last
``n_obs_steps`` states, trained with DDPM's noise-prediction loss

    L = E_{k, eps} || eps - eps_theta(sqrt(abar_k) A^0 + sqrt(1 - abar_k) eps, k | O) ||^2   (paper, Eq. 4-5)

and run receding-horizon: execute ``n_action_steps`` actions of each denoised chunk, then plan again.

What this module adds to LeRobot's policy: the mapping of our 39-d states to LeRobot's features
(``observation.state`` = the hand position and gripper opening, s[0:4]; ``observation.environment_state`` =
objects, previous frame and goal, s[4:39]), min-max normalisation of states and actions to [-1, 1] (as the
reference code's ``LinearNormalizer`` does for both, with its range floor of 1e-4; LeRobot's own mapping would
leave ``observation.environment_state`` unnormalised), the training windows (LeRobot's ``delta_timestamps``
convention: states t-1..t, actions t-1..t+14, padded at the episode end by repeating the last action, with no
window starting in an episode's last ``drop_n_last_frames`` frames, as LeRobot's ``EpisodeAwareSampler`` drops
them), and a harness policy that evaluates in float64 with seeded sampling noise, so that an evaluation is the
same on any x86-64 CPU. Training draws LeRobot's diffusion noise from a torch generator state of its own, so
nothing that runs between two ``fit`` calls (a curve evaluation) changes it.

Where it differs from the reference: no EMA of the weights (the paper evaluates an EMA model; LeRobot 0.4.4's
``DiffusionPolicy`` has none).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from ifobench.inverse_dynamics import WithInverseDynamics, transition_starts

ROBOT = slice(0, 4)
"""hand xyz and gripper opening: LeRobot's ``observation.state``"""
ENVIRONMENT = slice(4, 39)
"""objects (two slots of position and quaternion), the previous frame's copy, the goal: ``observation.environment_state``"""
NOISE_SEED = 0
"""seed of the sampling noise, drawn afresh at every ``reset``"""
LOG_EVERY = 1000
"""training steps between logged losses"""


@contextmanager
def float64_default() -> Iterator[None]:
    """torch's default dtype set to float64 for the block."""
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        yield
    finally:
        torch.set_default_dtype(default)


@dataclass
class DiffusionSettings:
    """The ``DiffusionConfig`` fields the submissions set; everything else is LeRobot's default."""

    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    down_dims: list[int] = field(default_factory=lambda: [32, 64, 128])
    diffusion_step_embed_dim: int = 32
    num_train_timesteps: int = 100
    noise_scheduler_type: str = "DDIM"
    num_inference_steps: int = 10

    def config(self, act_dim: int) -> DiffusionConfig:
        values = asdict(self)
        values["down_dims"] = tuple(values["down_dims"])
        return DiffusionConfig(
            **values,
            drop_n_last_frames=self.horizon - self.n_action_steps - self.n_obs_steps + 1,
            input_features={
                "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(ROBOT.stop - ROBOT.start,)),
                "observation.environment_state": PolicyFeature(type=FeatureType.ENV,
                                                               shape=(ENVIRONMENT.stop - ENVIRONMENT.start,)),
            },
            output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(act_dim,))},
            device="cpu",
        )


RANGE_EPS = 1e-4
"""a dimension whose range is below this is treated as constant (the reference ``LinearNormalizer``'s ``range_eps``)"""


def min_max(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-dimension (low, high) for mapping to [-1, 1]; a (near-)constant dimension gets a unit range."""
    low, high = x.min(0).values, x.max(0).values
    return low, torch.where(high - low < RANGE_EPS, low + 1.0, high)


def to_unit(x: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    return 2.0 * (x - low) / (high - low) - 1.0


def training_windows(demos, n_obs: int, horizon: int, drop_last: int = 0
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For every frame t of every episode but its last ``drop_last``: state rows t-n_obs+1..t, action rows
    t-n_obs+1..t-n_obs+horizon (clamped to the episode, as LeRobot pads), and which action rows lie past the
    episode's end."""
    obs_rows, act_rows, pads = [], [], []
    for start, length in zip(demos.episode_starts.tolist(), demos.episode_lengths.tolist()):
        t = torch.arange(max(1, length - drop_last))[:, None]
        obs_offsets = torch.arange(-n_obs + 1, 1)[None, :]
        act_offsets = torch.arange(-n_obs + 1, -n_obs + 1 + horizon)[None, :]
        obs_rows.append(start + (t + obs_offsets).clamp(0, length - 1))
        act_rows.append(start + (t + act_offsets).clamp(0, length - 1))
        pads.append(t + act_offsets > length - 1)
    return torch.cat(obs_rows), torch.cat(act_rows), torch.cat(pads)


def frame_actions(demos, transition_actions: torch.Tensor) -> torch.Tensor:
    """An action for every frame from one per transition (s_t, s_t+1), in ``demos.transitions()`` order: an
    episode's last frame, which starts no transition, repeats the action before it, as LeRobot pads."""
    actions = transition_actions.new_zeros((len(demos.states), transition_actions.shape[1]))
    actions[transition_starts(demos)] = transition_actions
    last = demos.episode_starts + demos.episode_lengths - 1
    has_previous = demos.episode_lengths > 1
    actions[last[has_previous]] = actions[last[has_previous] - 1]
    return actions


def warmup_hold_cosine(warmup: int, hold_until: int, total: int):
    """The learning-rate factor at each step: linear warm-up over ``warmup`` steps, the peak until ``hold_until``,
    then a cosine decay to 0 at ``total``. With ``hold_until == warmup`` it is diffusers' ``cosine`` schedule with
    warm-up, LeRobot's preset for Diffusion Policy, step for step."""

    def factor(step: int) -> float:
        if step < warmup:
            return float(step) / float(max(1, warmup))
        if step < hold_until:
            return 1.0
        progress = float(step - hold_until) / float(max(1, total - hold_until))
        return max(0.0, 0.5 * (1.0 + math.cos(math.pi * 0.5 * 2.0 * progress)))

    return factor


class DiffusionTrainer:
    """LeRobot's ``DiffusionPolicy`` with its own optimiser preset and its cosine schedule with warm-up over
    ``gradient_steps``, trained on windows of the demonstrations' states. ``fit`` may be called again with new
    actions (BCO's relabelling) and continues the same model, optimiser and schedule; ``hold_until`` keeps the
    learning rate at its peak until that step, so that the decay falls on the last fit alone."""

    def __init__(self, settings: DiffusionSettings, demos, act_low: torch.Tensor, act_high: torch.Tensor,
                 gradient_steps: int, batch_size: int, seed: int, hold_until: int | None = None):
        self.settings, self.batch_size, self.gradient_steps = settings, batch_size, gradient_steps
        self.act_dim = len(act_low)
        config = settings.config(self.act_dim)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)  # LeRobot draws the initial weights, diffusion noise and timesteps globally
            self.policy = DiffusionPolicy(config)
            self.rng_state = torch.get_rng_state()
        self.optimiser = config.get_optimizer_preset().build(self.policy.parameters())
        warmup = config.scheduler_warmup_steps
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimiser, warmup_hold_cosine(warmup, max(warmup, hold_until or 0), gradient_steps))
        state_low, state_high = min_max(demos.states)
        self.stats = {"state_low": state_low, "state_high": state_high, "act_low": act_low, "act_high": act_high}
        self.states = to_unit(demos.states, state_low, state_high)
        self.obs_rows, self.act_rows, self.pads = training_windows(demos, settings.n_obs_steps, settings.horizon,
                                                                   config.drop_n_last_frames)
        self.generator = torch.Generator().manual_seed(seed)
        self.step = 0

    def fit(self, actions: torch.Tensor, steps: int, log) -> None:
        """``steps`` Adam steps of the noise-prediction loss on one action per frame, min-max normalised by the
        trainer's action range."""
        actions = to_unit(actions, self.stats["act_low"], self.stats["act_high"])
        self.policy.train()
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self.rng_state)
            for step in range(self.step, self.step + steps):
                i = torch.randint(len(self.obs_rows), (self.batch_size,), generator=self.generator)
                window = self.states[self.obs_rows[i]]
                batch = {"observation.state": window[..., ROBOT],
                         "observation.environment_state": window[..., ENVIRONMENT],
                         "action": actions[self.act_rows[i]], "action_is_pad": self.pads[i]}
                loss, _ = self.policy.forward(batch)
                self.optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), 10.0)  # LeRobot's training default
                self.optimiser.step()
                self.scheduler.step()
                if step % LOG_EVERY == 0 or step == self.gradient_steps - 1:
                    log(step=step, diffusion_loss=loss.item(), learning_rate=self.scheduler.get_last_lr()[0])
            self.rng_state = torch.get_rng_state()
        self.step += steps

    def harness_policy(self) -> DiffusionHarnessPolicy:
        return DiffusionHarnessPolicy(self.settings, self.policy.state_dict(), self.act_dim, self.stats)


class DiffusionHarnessPolicy:
    """The trained policy for the harness: ``act(obs[N, 39])``, receding-horizon through LeRobot's
    ``select_action`` (its queues of the last ``n_obs_steps`` states and of the planned actions), in float64 with
    sampling noise from a generator re-seeded at every ``reset``."""

    def __init__(self, settings: DiffusionSettings, weights: dict[str, torch.Tensor], act_dim: int,
                 stats: dict[str, torch.Tensor]):
        self.settings, self.act_dim, self.stats = settings, act_dim, stats
        self.weights = {k: v.detach().clone() for k, v in weights.items()}
        self.model = DiffusionPolicy(settings.config(act_dim))
        self.model.load_state_dict(self.weights)
        self.model.double().eval()
        self.noise = torch.Generator().manual_seed(NOISE_SEED)

    def reset(self) -> None:
        self.model.reset()
        self.noise = torch.Generator().manual_seed(NOISE_SEED)

    def _features(self, states: np.ndarray) -> dict[str, torch.Tensor]:
        s = self.stats
        x = to_unit(torch.as_tensor(states, dtype=torch.float64), s["state_low"].double(), s["state_high"].double())
        return {"observation.state": x[..., ROBOT], "observation.environment_state": x[..., ENVIRONMENT]}

    def _in_action_units(self, action: torch.Tensor) -> np.ndarray:
        low, high = self.stats["act_low"].double(), self.stats["act_high"].double()
        return ((action + 1.0) / 2.0 * (high - low) + low).float().numpy()

    def _noise(self, n: int, generator: torch.Generator) -> torch.Tensor:
        return torch.randn((n, self.settings.horizon, self.act_dim), generator=generator, dtype=torch.float64)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        with float64_default():  # LeRobot builds its timestep embedding in the default dtype
            action = self.model.select_action(self._features(obs), noise=self._noise(len(obs), self.noise))
        return self._in_action_units(action)

    @torch.no_grad()
    def plan(self, history: np.ndarray) -> np.ndarray:
        """The ``n_action_steps`` actions planned from state histories ``[N, n_obs_steps, 39]``, as ``act`` plans
        them at a replanning step but without its queues and with the noise of a fresh ``reset``: for analysis
        on given states (``perf/teacher_forced_actions.py``)."""
        noise = self._noise(len(history), torch.Generator().manual_seed(NOISE_SEED))
        with float64_default():
            chunk = self.model.diffusion.generate_actions(self._features(history), noise=noise)
        return self._in_action_units(chunk)

    def save(self, directory: str | Path) -> None:
        directory = Path(directory)
        save_file({**{f"model.{k}": v.contiguous() for k, v in self.weights.items()}, **self.stats},
                  directory / "policy.safetensors")
        (directory / "policy.json").write_text(json.dumps({"settings": asdict(self.settings), "act_dim": self.act_dim}))

    @classmethod
    def load(cls, directory: str | Path) -> DiffusionHarnessPolicy:
        directory = Path(directory)
        tensors = load_file(directory / "policy.safetensors")
        meta = json.loads((directory / "policy.json").read_text())
        weights = {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}
        stats = {k: v for k, v in tensors.items() if not k.startswith("model.")}
        return cls(DiffusionSettings(**meta["settings"]), weights, meta["act_dim"], stats)


class DiffusionIfOPolicy(WithInverseDynamics):
    """``diffusion-policy-ifo``'s policy, saved with the inverse dynamics model that labelled its demonstrations."""

    policy_class = DiffusionHarnessPolicy
