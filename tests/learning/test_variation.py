"""Variation operators against hand-computed steps and their stated rates."""

from __future__ import annotations

import numpy as np
import pytest

from learning.variation import (
    THESIS_VALUES,
    CMAImprovement,
    DiscreteResample,
    GaussianMutation,
    IsoLineDD,
    PolynomialMutation,
    RandomSampling,
    from_config,
    named,
    parse_settings,
    polynomial_delta,
    settings_of,
)


def test_thesis_values_are_the_21_steps_of_0_05():
    assert len(THESIS_VALUES) == 21 and THESIS_VALUES[1] == 0.05 and THESIS_VALUES[-1] == 1.0


def test_discrete_resample_redraws_about_5_percent_of_genes_among_the_values():
    op = DiscreteResample()
    rng = np.random.default_rng(0)
    parents = op.sample(rng, 4000, 36)
    assert np.isin(parents, THESIS_VALUES).all()
    children = op(rng, parents)
    assert np.isin(children, THESIS_VALUES).all()
    changed = np.mean(children != parents)
    # a redraw hits the old value 1 time in 21, so the visible change rate is 0.05 * 20 / 21
    assert changed == pytest.approx(0.05 * 20 / 21, abs=0.002)
    assert parents is not children


def test_polynomial_delta_matches_the_closed_form():
    eta = 10.0
    # u = 0.25: (0.5)^(1/11) - 1; u = 0.75: 1 - (0.5)^(1/11); u = 0.5: 0
    expected = [0.5 ** (1 / 11) - 1, 0.0, 1 - 0.5 ** (1 / 11), 1 - 0.2 ** (1 / 11)]
    got = polynomial_delta(np.array([0.25, 0.5, 0.75, 0.9]), eta)
    assert got == pytest.approx(expected)


def test_polynomial_mutation_rate_range_and_clipping():
    op = PolynomialMutation(eta=10, rate=1 / 8)
    rng = np.random.default_rng(1)
    parents = np.full((20000, 8), 0.5)
    children = op(rng, parents)
    assert np.mean(children != parents) == pytest.approx(1 / 8, abs=0.005)
    assert children.min() >= 0 and children.max() <= 1
    edge = op(rng, np.ones((20000, 8)))
    assert edge.max() == 1.0 and np.mean(edge == 1.0) > 0.9  # upward steps are clipped back to 1


def test_gaussian_mutation_has_the_requested_spread():
    op = GaussianMutation(sigma=0.05)
    children = op(np.random.default_rng(2), np.full((50000, 2), 0.5))
    assert np.std(children - 0.5) == pytest.approx(0.05, rel=0.03)


def test_iso_line_moves_along_the_line_between_two_elites():
    op = IsoLineDD(sigma_iso=0.0, sigma_line=0.2)
    x = np.tile([0.4, 0.4], (1000, 1))
    y = np.tile([0.6, 0.5], (1000, 1))  # 5 sigma from the bounds: no clipping
    children = op(np.random.default_rng(3), np.concatenate([x, y]))
    assert children.shape == (1000, 2)
    t = (children[:, 0] - 0.4) / 0.2
    assert np.allclose(children[:, 1], 0.4 + 0.1 * t)  # on the line through x and y
    assert np.std(t) == pytest.approx(0.2, rel=0.1)
    assert op.parents == 2


@pytest.mark.parametrize("op", [DiscreteResample(rate=0.1), PolynomialMutation(eta=5, rate=0.2),
                                GaussianMutation(sigma=0.3), IsoLineDD(0.02, 0.1)])
def test_operators_round_trip_their_config_and_use_only_the_given_rng(op):
    clone = from_config(op.config())
    parents = np.random.default_rng(4).random((10 * op.parents, 6))
    a = op(np.random.default_rng(9), parents)
    b = clone(np.random.default_rng(9), parents)
    assert np.array_equal(a, b)


def test_random_sampling_ignores_its_parents_and_draws_the_thesis_values():
    op = named("random", DiscreteResample())
    assert isinstance(op, RandomSampling)
    parents = np.zeros((500, 36))
    children = op(np.random.default_rng(0), parents)
    assert children.shape == (500, 36) and np.isin(children, THESIS_VALUES).all()
    assert (children != 0).mean() > 0.9  # about 20 of 21 values differ from the parent's
    op.check(36)
    assert from_config(op.config()).config() == op.config()


def test_named_operators_keep_the_tasks_range():
    task_op = PolynomialMutation(low=-1.0, high=2.0)
    assert named("thesis", task_op) is task_op
    iso = named("isoline", task_op)
    assert isinstance(iso, IsoLineDD) and (iso.low, iso.high) == (-1.0, 2.0)
    rnd = named("random", task_op)
    assert isinstance(rnd, RandomSampling) and rnd.values is None
    samples = rnd(np.random.default_rng(1), np.zeros((300, 4)))
    assert samples.min() >= -1.0 and samples.max() <= 2.0 and samples.min() < 0.0 and samples.max() > 1.0
    with pytest.raises(ValueError, match="unknown operator"):
        named("cma", task_op)


def test_settings_text_reads_as_keyword_arguments():
    assert parse_settings("emitters=5, sigma0=0.2,learn_from=clipped,") == {
        "emitters": 5, "sigma0": 0.2, "learn_from": "clipped"}
    assert isinstance(parse_settings("optimizing=2")["optimizing"], int)
    assert parse_settings("") == {}
    for bad in ("sigma0", "=0.2", "sigma0=", "emitters=5;sigma0=0.2"):
        with pytest.raises(ValueError, match="KEY=VALUE"):
            parse_settings(bad)


def test_named_operators_take_settings_but_not_the_tasks_range():
    task_op = DiscreteResample()
    cma = named("cmame", PolynomialMutation(low=-1.0, high=2.0), {"sigma0": 0.2, "optimizing": 2})
    assert cma.config() == CMAImprovement(low=-1.0, high=2.0, sigma0=0.2, optimizing=2).config()
    assert named("thesis", task_op, {"rate": 0.1}).rate == 0.1 and task_op.rate == 0.05  # a copy
    assert named("isoline", task_op, {"sigma_line": 0.1}).sigma_line == 0.1
    assert settings_of(CMAImprovement()) == {"emitters": 10, "sigma0": 0.1, "learn_from": "drawn", "optimizing": 0}
    assert "low" not in settings_of(IsoLineDD()) and "parents" not in settings_of(IsoLineDD())
    with pytest.raises(ValueError, match=r"no setting sigma\b.*emitters \(default 10\)"):
        named("cmame", task_op, {"sigma": 0.2})
    with pytest.raises(ValueError, match="no setting high"):  # the range is the task's
        named("isoline", task_op, {"high": 5.0})
    with pytest.raises(ValueError, match="CMAImprovement: optimizing must be"):
        named("cmame", task_op, {"optimizing": 11})
