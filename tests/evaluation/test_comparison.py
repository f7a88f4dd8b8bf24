"""Learned values beside the references: losses are found and named in words."""

from fluidmanip.reports import comparison

KINDS = {"full": comparison.LEARNED, "gns": comparison.LEARNED, "static": comparison.TRIVIAL, "carried": comparison.TRIVIAL, "chaos_floor": comparison.FLOOR}


def test_a_learned_value_worse_than_the_best_trivial_one_is_a_loss():
    values = {"full": 8.3, "gns": 1.2, "static": 1.9, "carried": 4.0, "chaos_floor": 1.0}
    assert comparison.losses("Stirring", values, KINDS) == [comparison.Loss("Stirring", "full", 8.3, "static", 1.9)]
    # Higher-is-better measures turn it round.
    assert [loss.model for loss in comparison.losses("S", values, KINDS, higher_is_better=True)] == ["gns"]


def test_losses_are_named_in_words_with_the_chaos_floor_beside():
    lines = comparison.verdict_lines({"Stirring": {"full": 8.3, "static": 1.9, "chaos_floor": 1.0},
                             "Teapot": {"full": 12.6, "static": 30.0, "chaos_floor": 2.0}}, KINDS, "Chamfer distance, mm")
    text = "\n".join(lines)
    assert "- Stirring: full 8.3 mm is worse than the trivial static 1.9 mm." in text
    assert "Teapot: full" not in text  # it beats static there
    assert "Stirring 1.0 mm (best learned 8.3× it)" in text and "Teapot 2.0 mm (best learned 6.3× it)" in text


def test_no_loss_says_so():
    lines = comparison.verdict_lines({"Teapot": {"full": 12.6, "static": 30.0}}, KINDS, "Chamfer distance, mm")
    assert lines == ["Every learned value beats the best trivial predictor on every row (Chamfer distance, mm)."]
    assert comparison.verdict_lines({"Teapot": {"full": 12.6}}, KINDS, "Chamfer") == []  # nothing to compare with


def test_kinds_of_rows_from_before_they_were_recorded():
    assert comparison.kind_of({"chamfer_mm_mean": 1.0}, "full") is comparison.LEARNED
    assert comparison.kind_of({"mean_rad_s": 1.0}, "ground truth") is None
    assert comparison.kind_of({"kind": "trivial"}, "static") is comparison.TRIVIAL
