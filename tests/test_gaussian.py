"""Gaussian latents: the reparameterised sample at a temperature, from a seeded RNG."""

import torch

from gesturegen.modules.gaussian import reparameterise


def _rng(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_temperature_scales_the_noise_exactly():
    mu, logvar = torch.randn(3, 5), torch.randn(3, 5)
    std = torch.exp(0.5 * logvar)
    one = reparameterise(mu, logvar, True, temperature=1.0, generator=_rng(7))
    two = reparameterise(mu, logvar, True, temperature=2.0, generator=_rng(7))
    torch.testing.assert_close((two - mu) / std, 2 * (one - mu) / std)
    eps = torch.randn(mu.shape, generator=_rng(7))
    torch.testing.assert_close(one, mu + eps * std)


def test_temperature_zero_or_no_sampling_gives_the_mean():
    mu, logvar = torch.randn(4), torch.randn(4)
    assert reparameterise(mu, logvar, True, temperature=0.0) is mu
    assert reparameterise(mu, logvar, False, temperature=1.0, generator=_rng(0)) is mu


def test_seeded_rng_repeats_and_differs_by_seed():
    mu, logvar = torch.zeros(100), torch.zeros(100)
    a = reparameterise(mu, logvar, True, generator=_rng(1))
    b = reparameterise(mu, logvar, True, generator=_rng(1))
    c = reparameterise(mu, logvar, True, generator=_rng(2))
    torch.testing.assert_close(a, b)
    assert not torch.equal(a, c)


def test_without_an_rng_the_global_one_is_used_as_in_training():
    mu, logvar = torch.randn(6), torch.randn(6)
    torch.manual_seed(3)
    z = reparameterise(mu, logvar, True)
    torch.manual_seed(3)
    torch.testing.assert_close(z, mu + torch.randn_like(mu) * torch.exp(0.5 * logvar))
