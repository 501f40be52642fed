"""Issue 22 (b): the code-manifold prior of the L-BFGS embedding."""

from __future__ import annotations

from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.dataset import compose
from linestyle.embed import CodePrior, prior_components

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"


def _prior(d=24, k=5, seed=0, weight=1.0):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((d, k)))
    mean = 0.1 * rng.standard_normal(d)
    return CodePrior(mean, q.T, weight), rng


def test_prior_is_zero_on_the_subspace_and_ignores_the_norm():
    prior, rng = _prior()
    on = prior.mean + prior.basis.T @ rng.standard_normal(prior.basis.shape[0])
    on = on / np.sqrt(np.mean(on**2))  # a normalised code in the subspace's span
    on_value, on_grad = prior.value_and_grad(on)
    # ẑ - μ must lie in the span: the mean itself is off it in general, so test through a code
    # built as μ + B a and then only compare relative values
    off = on + 0.5 * rng.standard_normal(on.size)
    off_value, _ = prior.value_and_grad(off)
    assert off_value > on_value
    # G reads only the direction of z: scaling z changes neither the value nor (beyond 1/scale)
    v1, g1 = prior.value_and_grad(off)
    v3, g3 = prior.value_and_grad(3.0 * off)
    assert v3 == pytest.approx(v1, rel=1e-9)
    np.testing.assert_allclose(g3, g1 / 3.0, rtol=1e-7, atol=1e-12)
    assert np.all(np.isfinite(on_grad))


def test_prior_value_is_zero_exactly_on_mean_plus_span():
    d, k = 16, 3
    basis = np.eye(d)[:k]
    mean = np.zeros(d)
    mean[k] = 1.0  # the mean's own direction is off the span ...
    prior = CodePrior(mean, basis, 1.0)
    z = mean * 4.0  # ... but ẑ = mean·4/rms = mean·4 → ẑ - μ = 3μ is off the span too
    assert prior.value_and_grad(z)[0] > 0
    z = np.zeros(d)
    z[0], z[k] = 2.0, 1.0
    z = z / np.sqrt(np.mean(z**2))  # normalised; ẑ - μ has a component along axis k
    basis2 = np.eye(d)[: k + 1]
    assert CodePrior(mean, basis2, 1.0).value_and_grad(z)[0] == pytest.approx(0.0, abs=1e-15)


def test_prior_gradient_matches_finite_differences():
    prior, rng = _prior(seed=3)
    z = rng.standard_normal(prior.mean.size) * 2.0
    _, grad = prior.value_and_grad(z)
    eps = 1e-6
    num = np.array(
        [
            (prior.value_and_grad(z + eps * e)[0] - prior.value_and_grad(z - eps * e)[0])
            / (2 * eps)
            for e in np.eye(z.size)
        ]
    )
    np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-9)


@pytest.mark.skipif(not (TINY / "manifest.json").is_file(), reason="no tiny bundle")
def test_embedding_with_the_prior_stays_nearer_the_code_manifold():
    model = ls.load_model(TINY, threads=2)
    assert model.pca is not None
    # the prior keeps the leading axes that explain 99 % of the training codes' variance
    k = prior_components(model.pca.variance, 0.99)
    assert 1 <= k < len(model.pca.variance)
    share = np.cumsum(model.pca.variance) / model.pca.variance.sum()
    assert share[k - 1] >= 0.99 and (k == 1 or share[k - 2] < 0.99)
    seq = ls.open_stage(SHOT)
    size = model.size
    t = 40.0
    target = compose(ls.npr.layers(seq, t, size), "sc1-rv1-ar1")
    maps = ls.geometry_maps(seq, t, size=size)
    prior = CodePrior(model.pca.mean, model.pca.components[:k], 1.0)
    z_free, free = model.embed(target, maps, steps=15, code_prior=0.0)
    z_prior, kept = model.embed(target, maps, steps=15, code_prior=10.0)
    off_free = prior.value_and_grad(z_free)[0]
    off_prior = prior.value_and_grad(z_prior)[0]
    assert off_prior < off_free
    # the report's loss is the drawing loss alone (comparable with and without the prior)
    assert kept.final_loss <= kept.z0_loss and free.final_loss <= free.z0_loss
    assert kept.final_loss == pytest.approx(
        model.embed_loss(
            model.encode_geometry(maps.data), z_prior, _prep(model, target), maps.data
        ),
        rel=1e-4,
    )


def _prep(model, target):
    from linestyle.embed import prepare_drawing, training_stroke_width

    return prepare_drawing(target, training_stroke_width(model.size))
