"""Networks of the SAC core: a tanh-Gaussian actor and twin Q critics evaluated as one batched ensemble."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.func import functional_call
from torch.nn import functional as F

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
_LOG_2PI = math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


def in_float64(module: nn.Module, *inputs: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, ...]:
    """``module(*inputs)`` computed on float64 copies of the inputs, parameters and buffers.

    Evaluation actions are computed this way and rounded to float32, so that they do not depend on the CPU: a
    float32 GEMM sums in the order of the kernel the BLAS picks for the CPU (AVX-512, AVX2, ...), which changes the
    last bits of an action, and a contact-rich episode then ends elsewhere. In float64 the kernels still disagree,
    but by far less than float32's rounding step, so the rounded actions agree unless a value falls within about
    1e-16 of a float32 rounding boundary (tested under several MKL kernels in ``tests/test_sac.py``).
    """
    state = {name: t.double() for name, t in (*module.named_parameters(), *module.named_buffers())}
    return functional_call(module, state, tuple(x.double() for x in inputs))


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """MLP ``in_dim -> hidden... -> out_dim`` with ``activation`` (ReLU) between layers."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), activation()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def gaussian_head(out: torch.Tensor, act_dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's last layer ``[..., 2A]`` as the mean and clamped log standard deviation of the pre-tanh Gaussian."""
    mean, log_std = out.split(act_dim, dim=-1)
    return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


def squashed_sample(mean: torch.Tensor, log_std: torch.Tensor, eps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``a = tanh(mean + exp(log_std) eps)`` and its log-probability, with the tanh change of variables
    ``log pi(a|s) = log N(u; mu, sigma) - sum log(1 - tanh(u)^2)`` written in its stable softplus form."""
    u = mean + log_std.exp() * eps
    log_prob = (-0.5 * eps.square() - log_std - 0.5 * _LOG_2PI).sum(-1)
    log_prob = log_prob - (2.0 * (_LOG_2 - u - F.softplus(-2.0 * u))).sum(-1)
    return torch.tanh(u), log_prob


class Actor(nn.Module):
    """Squashed Gaussian policy: ``a = tanh(mu + sigma * eps)`` (Haarnoja et al. 2018, appendix C)."""

    def __init__(self, in_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(in_dim, hidden, 2 * act_dim)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and clamped log standard deviation of the pre-tanh Gaussian."""
        return gaussian_head(self.net(x), self.act_dim)

    def sample(self, x: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action and its log-probability (``squashed_sample``)."""
        mean, log_std = self(x)
        return squashed_sample(mean, log_std, torch.randn(mean.shape, generator=generator, dtype=mean.dtype))

    def log_prob(self, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``log pi(a|s)`` of given squashed actions (AIRL's discriminator needs it)."""
        mean, log_std = self(x)
        u = torch.atanh(action.clamp(-1.0 + 1e-6, 1.0 - 1e-6))
        z = (u - mean) / log_std.exp()
        log_prob = (-0.5 * z.square() - log_std - 0.5 * _LOG_2PI).sum(-1)
        return log_prob - (2.0 * (_LOG_2 - u - F.softplus(-2.0 * u))).sum(-1)

    def mode(self, x: torch.Tensor) -> torch.Tensor:
        """The deterministic action ``tanh(mu)`` used for evaluation, computed in float64 and rounded to float32
        so that it does not depend on the CPU's GEMM kernel (``in_float64``)."""
        return torch.tanh(in_float64(self, x)[0]).float()


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied at once with ``torch.baddbmm`` (weights ``[n, in, out]``)."""

    def __init__(self, n: int, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(n, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleLayerNorm(nn.Module):
    """Layer normalisation over the last dimension with a learned scale and shift per ensemble member."""

    def __init__(self, n: int, dim: int):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n, 1, dim))
        self.bias = nn.Parameter(torch.zeros(n, 1, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.layer_norm(x, x.shape[-1:]) * self.weight + self.bias


class TwinCritic(nn.Module):
    """Clipped double-Q critics (Fujimoto et al. 2018) as one ensemble: ``Q(s, a) -> [n, B]``.

    With ``layer_norm`` each hidden layer is Linear -> LayerNorm -> ReLU, as RLPD's critics (Ball et al. 2023,
    Sec. 4.2): the features of any input, however far outside the replay data, have the norm of the features the
    critic was fitted on, so the head cannot extrapolate Q without bound from one extreme input dimension.
    The scalar output layer is a multiply-and-sum: a batched GEMM with one output column is slow on CPU.
    """

    def __init__(self, in_dim: int, hidden: tuple[int, ...], n: int = 2, layer_norm: bool = False):
        super().__init__()
        self.n = n
        dims = (in_dim, *hidden)
        self.layers = nn.ModuleList(EnsembleLinear(n, i, o) for i, o in zip(dims[:-1], dims[1:]))
        self.norms = nn.ModuleList(EnsembleLayerNorm(n, o) if layer_norm else nn.Identity() for o in hidden)
        head = EnsembleLinear(n, dims[-1], 1)
        self.head_weight = nn.Parameter(head.weight.detach().transpose(1, 2).contiguous())
        self.head_bias = nn.Parameter(head.bias.detach().view(n, 1))

    def forward(self, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        h = torch.cat([x, action], dim=-1).expand(self.n, -1, -1)
        for layer, norm in zip(self.layers, self.norms):
            h = F.relu(norm(layer(h)))
        return (h * self.head_weight).sum(-1) + self.head_bias
