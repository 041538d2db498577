"""dexvil.core.intervals: one method per kind of cell, and paired differences on shared episodes."""

import numpy as np
import pytest

from dexvil.core.intervals import (
    cell_interval,
    cell_method,
    episode_matrix,
    joint_bootstrap,
    newcombe_paired,
    paired_difference,
    wilson_interval,
    wording,
)


def _episodes(successes, first=2_000_000):
    return [{"seed": first + i, "success": bool(s)} for i, s in enumerate(successes)]


def test_episode_matrix_aligns_seeds_by_episode_and_refuses_other_episodes():
    a = _episodes([1, 0, 1])
    b = list(reversed(_episodes([0, 0, 1])))  # the same episodes in another order
    assert episode_matrix([a, b]).tolist() == [[1, 0, 1], [0, 0, 1]]
    with pytest.raises(ValueError, match="different episodes"):
        episode_matrix([a, _episodes([1, 0, 1], first=10_000)])
    with pytest.raises(ValueError, match="at least one"):
        episode_matrix([])


def test_wilson_ends_are_exact_where_every_episode_is_alike():
    for trials in (1, 50, 100, 500, 1000):
        assert wilson_interval(0, trials)[0] == 0.0 and wilson_interval(trials, trials)[1] == 1.0, (
            "a final student with no success draws its error bar from exactly 0 (500 episodes left 4e-19 before)")


def test_one_seed_cells_are_wilson_and_several_the_joint_bootstrap():
    one = np.array([[1.0] * 45 + [0.0] * 5])
    assert cell_interval(one) == wilson_interval(45, 50) and cell_method(1) == "Wilson"
    several = np.array([[1.0] * 40 + [0.0] * 10, [1.0] * 30 + [0.0] * 20])
    assert cell_interval(several) == joint_bootstrap(several)
    assert cell_method(3) == "bootstrap over seeds and shared episodes"
    assert joint_bootstrap(np.ones((3, 20))) == (1.0, 1.0)
    assert cell_interval(np.ones((3, 20))) == wilson_interval(20, 20), "no zero-width interval for 60 successes"
    assert cell_interval(np.zeros((2, 100))) == wilson_interval(0, 100)


def test_shared_episodes_are_resampled_jointly_so_identical_seeds_do_not_narrow_the_interval():
    """Three seeds that agree on every episode carry no more information than one: resampling each seed's
    episodes apart (the old two-level bootstrap) would shrink the interval by about √3."""
    rng = np.random.default_rng(5)
    row = (rng.random(200) < 0.7).astype(float)
    def width(matrix):
        low, high = joint_bootstrap(matrix)
        return high - low

    one_width, three_width = width(row[None, :]), width(np.stack([row] * 3))
    assert three_width == pytest.approx(one_width, rel=0.05)
    independent = np.stack([(rng.random(200) < 0.7).astype(float) for _ in range(3)])
    assert width(independent) < 0.8 * one_width, "independent seeds do average out"


def test_paired_difference_on_the_same_episodes():
    rng = np.random.default_rng(1)
    b = (rng.random((3, 300)) < 0.6).astype(float)
    same, low_same, high_same = paired_difference(b, b)
    assert same == 0.0 and low_same < 0 < high_same, "B against itself: 0, within the spread of its seeds"
    better = b.copy()
    better[:, :100] = 1.0  # A also succeeds where B failed on the first 100 episodes
    mean, low, high = paired_difference(better, b)
    assert mean == pytest.approx(better.mean() - b.mean()) and 0 < low < mean < high
    # the same two cells, unpaired (A's episodes shuffled against B's), give a wider interval
    shuffled = better[:, rng.permutation(300)]
    _, unpaired_low, unpaired_high = paired_difference(shuffled, b)
    assert high - low < unpaired_high - unpaired_low
    with pytest.raises(ValueError, match="same episodes"):
        paired_difference(b, b[:, :10])
    single = paired_difference(np.array([[1.0, 1.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0, 1.0]]))
    assert single[0] == 0.25 and single[1] == 0.0 and single[2] <= 0.75


def test_a_paired_difference_no_bootstrap_can_leave_gets_newcombes_score_interval():
    everywhere = np.ones((3, 500))
    low_one, _ = wilson_interval(500, 500)
    assert paired_difference(everywhere, everywhere) == pytest.approx((0.0, low_one - 1, 1 - low_one)), (
        "every seed of both succeeds everywhere: the Wilson intervals' widths joined, not 0.000 to 0.000")
    assert newcombe_paired(everywhere[0], everywhere[0]) == paired_difference(everywhere, everywhere)
    won = paired_difference(np.ones((1, 50)), np.zeros((1, 50)))
    assert won[0] == 1.0 and 0.85 < won[1] < 1.0 == won[2], "A wins every episode: its lower end stays below 1"
    # Newcombe's example (36 both, 12 only A, 2 only B, 0 neither), by hand from his formula: the Wilson intervals
    # of 48/50 and 38/50 joined through phi = (36·0 − 12·2) / sqrt(48·2·38·12)
    a = np.array([1] * 48 + [0] * 2)
    b = np.array([1] * 36 + [0] * 12 + [1] * 2)
    (l1, u1), (l2, u2), phi = wilson_interval(48, 50), wilson_interval(38, 50), -24 / np.sqrt(48 * 2 * 38 * 12)
    below = np.sqrt((0.96 - l1) ** 2 - 2 * phi * (0.96 - l1) * (u2 - 0.76) + (u2 - 0.76) ** 2)
    above = np.sqrt((u1 - 0.96) ** 2 - 2 * phi * (u1 - 0.96) * (0.76 - l2) + (0.76 - l2) ** 2)
    assert newcombe_paired(a, b) == pytest.approx((0.2, 0.2 - below, 0.2 + above))
    assert newcombe_paired(a, b)[1:] == pytest.approx((0.0569, 0.3404), abs=1e-4)


def test_claims_are_worded_from_the_interval():
    assert wording((0.05, 0.01, 0.09), "DAgger", "BC") == "DAgger above BC: +0.050 (+0.010 to +0.090)"
    assert wording((-0.05, -0.09, -0.01), "touch", "no touch") == "touch below no touch: -0.050 (-0.090 to -0.010)"
    assert wording((0.005, -0.05, 0.06), "DAgger", "BC") == (
        "DAgger − BC: +0.005 (-0.050 to +0.060), no difference these episodes resolve")
