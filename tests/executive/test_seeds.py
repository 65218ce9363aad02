import pytest

from executive.seeds import (DEVELOPMENT, EVALUATION, UNASSIGNED, development_seeds, split_of, split_of_all)


def test_the_two_ranges_do_not_overlap_and_evaluation_is_the_issue_range():
    assert split_of(9000) == EVALUATION and split_of(9024) == EVALUATION and split_of(9025) == UNASSIGNED
    assert split_of(2000) == DEVELOPMENT and split_of(2999) == DEVELOPMENT
    assert split_of(1000) == UNASSIGNED  # tuned earlier defaults: neither held out nor development


def test_split_of_all_names_mixed_sets():
    assert split_of_all([2000, 2001]) == DEVELOPMENT
    assert split_of_all([2000, 9000]) == "mixed"


def test_development_seeds_refuse_to_leave_the_range():
    assert development_seeds(3) == [2000, 2001, 2002]
    with pytest.raises(ValueError):
        development_seeds(5, start=2998)
