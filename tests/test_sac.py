"""The SAC core: shapes, determinism, checkpoints, the step budget, and that the method's reward is optimised."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from _checks import wrong_permissions
from ifobench.rl import Batch, EnvReward, ReplayBuffer, SACConfig, SACPolicy, train_sac
from ifobench.rl.diffusion_discriminator import DIFOConfig, DiffusionDiscriminator
from ifobench.rl.discriminator import AdversarialReward, DiscriminatorConfig
from ifobench.rl.goals import RandomGoalTask
from ifobench.rl.networks import TwinCritic
from ifobench.rl.normalizer import CLIP, STD_FLOOR, RunningNorm
from ifobench.rl.sac import SACAgent

torch.set_num_threads(1)  # the 2 shared cores: one thread keeps these small tests fast under load

TINY = SACConfig(hidden=(32, 32), batch_size=32, learning_starts=50, buffer_size=5000, num_threads=1)


class PointEnv(gym.Env):
    """A 2-d point moved by its action, 20 steps an episode. Its own reward pays for going *away* from the
    origin, so a policy that heads to the origin follows the reward model, not the environment."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def __init__(self, budget: int | None = None):
        self.budget = budget
        self.steps = 0
        self.pos = np.zeros(2)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        self.pos, self.t = np.array([0.6, -0.6]), 0
        return self.pos.copy(), {}

    def step(self, action):
        self.steps += 1
        if self.budget is not None and self.steps > self.budget:
            raise RuntimeError("step budget exceeded")
        self.pos = np.clip(self.pos + 0.1 * np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.t += 1
        return self.pos.copy(), float(np.linalg.norm(self.pos)), False, self.t >= 20, {}


class ToOrigin:
    """Reward ``-|s'|``; checks it never sees the environment's reward."""

    def reward(self, batch: Batch) -> torch.Tensor:
        assert "env_reward" not in batch
        return -batch["next_obs"].norm(dim=-1)


def test_policy_shapes_and_determinism():
    policy = train_sac(PointEnv(), ToOrigin(), 60, seed=0, config=TINY)
    obs = np.random.default_rng(0).uniform(-1, 1, (7, 2))
    a = policy.act(obs)
    assert a.shape == (7, 2) and a.dtype == np.float32
    assert np.all(np.abs(a) <= 1.0)
    np.testing.assert_array_equal(a, policy.act(obs))


ACTIONS_UNDER_KERNELS = """
import hashlib, sys, numpy as np, torch
from ifobench.policies import MLPPolicy
from ifobench.rl.networks import Actor
torch.set_num_threads(int(sys.argv[1]))
rng = np.random.default_rng(0)  # torch's own random kernels differ between CPU capabilities, numpy's do not
actor, bc = Actor(39, 4, (256, 256)), MLPPolicy(39, 4, [256, 256])
with torch.no_grad():
    for p in [*actor.parameters(), *bc.parameters()]:
        p.copy_(torch.as_tensor(rng.uniform(-1, 1, p.shape) / np.sqrt(p.shape[-1])))
obs = rng.normal(0.0, 3.0, (500, 39))
with torch.inference_mode():
    x = torch.as_tensor(obs, dtype=torch.float32)
    for a in (torch.tanh(actor(x)[0]), actor.mode(x), torch.as_tensor(bc.act(obs))):
        print(hashlib.sha256(a.numpy().tobytes()).hexdigest())
"""


def test_evaluation_actions_do_not_depend_on_the_cpus_gemm_kernel():
    """MKL's AVX2, AVX and 'compatible' kernels (a stand-in for other CPUs: an AVX-512 Xeon and an AVX2 EPYC
    disagreed the same way) change float32 actions in their last bits; the float64-and-round evaluation actions
    of the SAC actor and the BC policy must not change at all, with one thread or two."""
    runs = {}
    for threads, env in [(1, {}), (2, {}), (1, {"MKL_CBWR": "COMPATIBLE"}), (1, {"MKL_CBWR": "AVX"}),
                         (1, {"MKL_CBWR": "COMPATIBLE", "ATEN_CPU_CAPABILITY": "default"})]:
        out = subprocess.run([sys.executable, "-c", ACTIONS_UNDER_KERNELS, str(threads)], env={**os.environ, **env},
                             capture_output=True, text=True, check=True).stdout.split()
        runs[(threads, *env.values())] = out
    float32, sac, bc = (set(hashes) for hashes in zip(*runs.values()))
    assert len(float32) > 1, "these settings no longer change the float32 GEMM, so the test shows nothing"
    assert len(sac) == 1 and len(bc) == 1


def test_budget_is_never_exceeded():
    env = PointEnv(budget=137)
    train_sac(env, ToOrigin(), 137, seed=0, config=TINY)
    assert env.steps == 137


def test_policy_save_load_is_bit_exact(tmp_path: Path):
    policy = train_sac(PointEnv(), ToOrigin(), 80, seed=1, config=TINY)
    policy.save(tmp_path / "policy")
    loaded = SACPolicy.load(tmp_path / "policy")
    obs = np.random.default_rng(1).uniform(-1, 1, (5, 2))
    np.testing.assert_array_equal(policy.act(obs), loaded.act(obs))
    assert {p.name for p in (tmp_path / "policy").iterdir()} == {"tensors.safetensors", "meta.json"}
    assert wrong_permissions(tmp_path / "policy") == {}


@pytest.mark.parametrize("layer_norm", [False, True])
def test_resume_continues_identically(tmp_path: Path, layer_norm: bool):
    config = dataclasses.replace(TINY, critic_layer_norm=layer_norm)
    first = tmp_path / "run"
    train_sac(PointEnv(), ToOrigin(), 100, seed=2, config=config, checkpoint=first)
    resumed = train_sac(PointEnv(), ToOrigin(), 200, seed=2, config=config, checkpoint=first)
    straight = train_sac(PointEnv(), ToOrigin(), 200, seed=2, config=config)
    obs = np.random.default_rng(2).uniform(-1, 1, (9, 2))
    np.testing.assert_array_equal(resumed.act(obs), straight.act(obs))


def _discriminator_reward() -> AdversarialReward:
    expert = [{"obs": torch.linspace(0.6, 0.0, 21)[:, None].repeat(1, 2) * torch.tensor([1.0, -1.0])}]
    return AdversarialReward(DiscriminatorConfig(features="ss", hidden=(16, 16)), expert, 2, 2, seed=3)


def _difo_reward() -> DiffusionDiscriminator:
    expert = [{"obs": torch.linspace(0.6, 0.0, 21)[:, None].repeat(1, 2) * torch.tensor([1.0, -1.0])}]
    config = DIFOConfig(hidden=(16, 16, 16), embedding=16, batch_size=16)
    return DiffusionDiscriminator(config, expert, 2, 2, seed=3)


@pytest.mark.parametrize("make_reward", [_discriminator_reward, _difo_reward])
def test_resume_restores_a_learned_reward_too(tmp_path: Path, make_reward):
    """A discriminator's weights, optimiser and generator (DIFO's: also its running min/max and noise draws) are
    part of the checkpoint: resuming is bit-exact."""
    train_sac(PointEnv(), make_reward(), 100, seed=4, config=TINY, checkpoint=tmp_path / "run")
    resumed = train_sac(PointEnv(), make_reward(), 200, seed=4, config=TINY, checkpoint=tmp_path / "run")
    straight = train_sac(PointEnv(), make_reward(), 200, seed=4, config=TINY)
    obs = np.random.default_rng(4).uniform(-1, 1, (9, 2))
    np.testing.assert_array_equal(resumed.act(obs), straight.act(obs))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert wrong_permissions(tmp_path / "run") == {}


def test_a_learning_reward_without_state_is_not_checkpointed(tmp_path: Path):
    class Forgetful(ToOrigin):
        def update(self, batch: Batch, step: int) -> dict[str, float]:
            return {}

    with pytest.raises(ValueError, match="Forgetful learns during training but has no state"):
        train_sac(PointEnv(), Forgetful(), 60, seed=0, config=TINY, checkpoint=tmp_path / "run")


def test_reward_model_is_what_is_optimised():
    policy = train_sac(PointEnv(), ToOrigin(), 1500, seed=0, config=SACConfig(
        hidden=(64, 64), batch_size=64, learning_starts=200, buffer_size=5000, num_threads=1))
    env = PointEnv()
    obs, _ = env.reset()
    for _ in range(20):
        obs, *_ = env.step(policy.act(obs[None])[0])
    assert np.linalg.norm(obs) < 0.2, obs


class TwoTargets:
    """A conditioner and its reward: each episode draws one of two targets as ``z``; the reward is ``-|s' - z|``.
    A policy that reads ``z`` must go to a different place for each (CALM's latent, GoalGAIL's goal)."""

    dim = 2
    targets = np.array([[0.6, 0.0], [0.0, -0.6]])  # both 0.6 from the start (0.6, -0.6), 0.85 apart

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def sample(self, obs: np.ndarray) -> np.ndarray:
        return self.targets[self.rng.integers(2)]

    def reward(self, batch: Batch) -> torch.Tensor:
        return -(batch["next_obs"] - batch["z"]).norm(dim=-1)


def test_a_conditioned_policy_follows_its_latent():
    hooks = TwoTargets()
    policy = train_sac(PointEnv(), hooks, 4000, seed=0, conditioner=hooks, config=SACConfig(
        hidden=(64, 64), batch_size=64, learning_starts=200, buffer_size=5000, num_threads=1))
    for z in hooks.targets:
        env = PointEnv()
        obs, _ = env.reset()
        for _ in range(20):
            obs, *_ = env.step(policy.act(obs[None], z[None])[0])
        assert np.linalg.norm(obs - z) < 0.25, (z, obs)  # one unconditioned end point is 0.42 from both


def test_relabelled_batches_are_what_is_rewarded():
    """The relabelling hook sees every sampled batch before the reward does (hindsight relabelling's place)."""
    seen = []

    def relabel(batch: Batch, replay: ReplayBuffer) -> Batch:
        future = replay.future_index(batch["index"], torch.Generator().manual_seed(len(seen)))
        seen.append(bool((replay.fields["episode"][future] == batch["episode"]).all()))
        return {**batch, "next_obs": replay.fields["next_obs"][future], "relabelled": torch.ones(len(future))}

    class Checks(ToOrigin):
        def reward(self, batch: Batch) -> torch.Tensor:
            assert "relabelled" in batch
            return super().reward(batch)

    train_sac(PointEnv(), Checks(), 120, seed=0, config=TINY, relabel=relabel)
    assert len(seen) == 120 - TINY.learning_starts + 1 and all(seen)


class KeepsReplay(ToOrigin):
    """Asks for the behaviour log-probabilities and keeps the agent and replay to look at them."""

    uses_behaviour_log_prob = True

    def bind(self, agent, replay) -> None:
        self.agent, self.replay = agent, replay


def test_behaviour_log_prob_is_the_density_of_the_policy_that_acted():
    model = KeepsReplay()
    # the actor and its input never change (no learning, no running normalisation), so it can be asked again
    frozen = SACConfig(**{**TINY.__dict__, "lr": 0.0, "normalize_obs": False})
    train_sac(PointEnv(), model, 120, seed=0, config=frozen)
    stored = model.replay.fields["behaviour_log_prob"][:120, 0]
    warm = frozen.learning_starts
    torch.testing.assert_close(stored[:warm], torch.full((warm,), -2 * np.log(2.0), dtype=torch.float32))
    obs, act = model.replay.fields["obs"][warm:120], model.replay.fields["act"][warm:120]
    inside = act.abs().max(-1).values < 0.99  # atanh of a saturated float32 action loses the digits
    assert inside.sum() > 20
    with torch.no_grad():
        again = model.agent.log_prob(obs, act)
    torch.testing.assert_close(stored[warm:][inside], again[inside], rtol=1e-3, atol=1e-3)
    assert "behaviour_log_prob" not in ReplayBuffer(10, 2, 2).fields


def test_replay_future_index_stays_in_episode():
    replay = ReplayBuffer(10, 1, 1)
    for episode_length in (4, 3, 5):
        for t in range(episode_length):
            replay.add(np.zeros(1), np.zeros(1), np.zeros(1), False)
        if episode_length != 5:
            replay.end_episode()
    index = torch.arange(replay.size)
    future = replay.future_index(index.repeat(50), torch.Generator().manual_seed(0))
    same = replay.fields["episode"][future] == replay.fields["episode"][index.repeat(50)]
    later = replay.fields["t"][future] >= replay.fields["t"][index.repeat(50)]
    assert bool(same.all()) and bool(later.all())


def test_metaworld_smoke_uses_env_reward_only_when_asked():
    policy = train_sac(RandomGoalTask("reach-v3", goal_seed=0, seed=0), EnvReward(), 60, seed=0, config=TINY)
    assert policy.act(np.zeros((2, 39))).shape == (2, 4)


def _puck_height_norm(std_floor: float) -> RunningNorm:
    """A normaliser that saw a hand coordinate moving and a puck height that barely did (push-v3 under random
    actions: std about 5e-6), as the SAC core's does during warm-up."""
    norm = RunningNorm(2, std_floor=std_floor)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        norm.update(np.array([rng.normal(0.0, 0.1), 0.02 + rng.normal(0.0, 5e-6)]))
    norm.freeze()
    return norm


def test_a_dimension_that_barely_moved_is_not_blown_up_to_the_clip_bound():
    """Issue 26: lifting the puck by 2 mm put its normalised height at the clip bound (20 stds of 1e-4), where the
    critic had never been fitted; with the std floor (1e-3, core 4) it is 2."""
    lifted = torch.tensor([[0.0, 0.022]])
    assert float(_puck_height_norm(STD_FLOOR).normalize(lifted)[0, 1]) == pytest.approx(2.0, rel=1e-3)
    assert float(_puck_height_norm(0.0).normalize(lifted)[0, 1]) == CLIP  # the old core's normaliser
    assert SACAgent(39, 4, SACConfig(), seed=0).norm.std_floor == STD_FLOOR


def test_a_zero_std_floor_is_the_old_normaliser_bit_for_bit():
    norm = _puck_height_norm(0.0)
    expected = torch.as_tensor(np.sqrt(norm.m2 / norm.count + norm.eps), dtype=torch.float32)
    assert torch.equal(norm.frozen_std, expected)


def _random_batch(n: int = 32) -> Batch:
    g = torch.Generator().manual_seed(0)
    return {"obs": torch.rand(n, 2, generator=g), "act": torch.rand(n, 2, generator=g) * 2 - 1,
            "next_obs": torch.rand(n, 2, generator=g), "terminated": torch.zeros(n)}


@pytest.mark.parametrize("fixed_alpha", [0.0, 0.2])
def test_a_fixed_temperature_is_never_tuned(fixed_alpha: float):
    """``fixed_alpha`` holds the temperature (the review's entropy ablation); by default it is tuned."""
    batch, reward = _random_batch(), torch.rand(32)
    fixed = SACAgent(2, 2, dataclasses.replace(TINY, fixed_alpha=fixed_alpha), seed=0)
    tuned = SACAgent(2, 2, TINY, seed=0)
    alphas = [float(fixed.update(batch, reward)["alpha"]) for _ in range(3)]
    assert alphas == [pytest.approx(fixed_alpha)] * 3
    tuned_alphas = [float(tuned.update(batch, reward)["alpha"]) for _ in range(3)]
    assert tuned_alphas[0] == pytest.approx(TINY.init_alpha) and tuned_alphas[2] != tuned_alphas[0]


def test_without_entropy_the_actor_only_climbs_q():
    """alpha = 0: L_pi = -E[min_i Q_i(s, a~)], no log pi term."""
    agent = SACAgent(2, 2, dataclasses.replace(TINY, fixed_alpha=0.0), seed=0)
    batch = _random_batch()
    x = agent.inputs(batch["obs"])
    generator_state = agent.generator.get_state()
    with torch.no_grad():
        pi_act, _ = agent.actor.sample(x, agent.generator)  # the action the update will draw first
    agent.generator.set_state(generator_state)
    actor_loss = float(agent.update(batch, torch.rand(32))["actor_loss"])
    with torch.no_grad():  # the actor's loss reads the critic after the critic's step, as the update does
        expected = -agent.critic(x, pi_act).min(0).values.mean()
    assert actor_loss == pytest.approx(float(expected), rel=1e-5)


def test_a_negative_fixed_temperature_is_refused():
    with pytest.raises(TypeError, match="fixed_alpha"):
        SACConfig(fixed_alpha=-0.1)


def test_the_learned_reward_draws_from_another_stream_than_the_agent():
    """The agent keeps the cell seed; the discriminator seeds from ``stream_seed(seed, "reward")``: its initial
    weights are no longer the actor's first draws reshaped (they were, with one seed for both)."""
    from ifobench.rl.seeding import stream_seed

    expert = [{"obs": torch.randn(6, 39), "act": torch.zeros(5, 4)}]
    agent = SACAgent(39, 4, SACConfig(), seed=0)
    actor_first = next(agent.actor.parameters()).detach().flatten()

    def discriminator_first(seed: int) -> torch.Tensor:
        reward = AdversarialReward(DiscriminatorConfig(features="ss"), expert, 39, 4, seed)
        return next(p for p in reward.net.parameters() if p.dim() == 2).detach().flatten()

    same_seed, own_stream = discriminator_first(0), discriminator_first(stream_seed(0, "reward"))
    n = min(len(actor_first), len(same_seed))
    assert abs(np.corrcoef(actor_first[:n], same_seed[:n])[0, 1]) > 0.99  # the defect core 3 removes
    assert abs(np.corrcoef(actor_first[:n], own_stream[:n])[0, 1]) < 0.05
    assert len({stream_seed(s, name) for s in range(3) for name in ("reward", "inverse_dynamics")}) == 6
    assert stream_seed(0, "reward") == stream_seed(0, "reward")


def test_a_layer_normed_critic_cannot_extrapolate_without_bound_from_one_input():
    """One input dimension far outside anything seen (a button height at the clip bound, scaled up): a plain critic's
    Q grows with it, a LayerNorm critic's stays within |w_head| sqrt(width) of its bias (Ball et al. 2023)."""
    torch.manual_seed(0)
    plain, normed = TwinCritic(6, (32, 32)), TwinCritic(6, (32, 32), layer_norm=True)
    obs, act = torch.randn(64, 4), torch.randn(64, 2)
    far = obs.clone()
    far[:, 0] = 1e4
    with torch.no_grad():
        bound = normed.head_weight.norm(dim=-1, keepdim=True) * 32**0.5
        assert ((normed(far, act) - normed.head_bias).abs() <= bound + 1e-4).all()
        assert (plain(far, act) - plain(obs, act)).abs().max() > 100 * bound.max()
