"""dexvil.experiments.summary: the paper's claims, each worded from a paired difference on the same episodes."""

from dexvil.experiments.summary import comparisons


def _result(experiment, name, successes, split="test", seed=0):
    episodes = [{"seed": 2_000_000 + i, "success": bool(s)} for i, s in enumerate(successes)]
    return {"experiment": experiment, "task": "pen", "name": name, "seed": seed, "per_episode": {split: episodes}}


def test_each_table1_view_compares_touch_with_no_touch_on_its_own_episodes():
    results = [_result("table1", "view_2/touch", [1] * 40), _result("table1", "view_2/no-touch", [1, 0] * 20),
               _result("table1", "view_1/touch", [1, 0] * 20), _result("table1", "view_1/no-touch", [1, 0] * 20),
               _result("table1", "view_4/touch", [1] * 40)]  # its other half has not run: no claim
    lines = comparisons(results)
    assert len(lines) == 2, lines
    view_1, view_2 = sorted(lines)
    assert view_2.startswith("- table1 pen view_2, test episodes (40; 1 and 1 seeds): touch above no touch: +0.500")
    assert view_1.startswith("- table1 pen view_1, test episodes (40; 1 and 1 seeds): touch − no touch: +0.000")
    assert view_1.endswith("no difference these episodes resolve")


def test_a_claim_falls_back_to_the_validation_episodes_and_names_them():
    results = [_result("fig4", "dagger", [1, 1, 0, 1], split="validation"),
               _result("fig4", "bc", [1, 0, 0, 1], split="validation")]
    assert comparisons(results) == [
        "- fig4 pen, validation episodes (4; 1 and 1 seeds): DAgger − BC: +0.250 (+0.000 to +0.750), "
        "no difference these episodes resolve"]
