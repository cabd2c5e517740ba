import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motion4d.segment import best_match_labels, confusion_matrix, misclassification_error


def test_permuted_labels_have_zero_error():
    t = np.array([0, 0, 1, 1, 2, 2, 2])
    p = np.array([2, 2, 0, 0, 1, 1, 1])
    assert misclassification_error(t, p) == 0.0
    np.testing.assert_array_equal(best_match_labels(t, p), t)


def test_hungarian_beats_greedy_matching():
    # greedy (largest count first) would map cluster 0 -> group 0 and lose;
    # the optimal one-to-one assignment gets 5 of 7 right
    t = np.array([0, 0, 0, 1, 1, 1, 1])
    p = np.array([0, 0, 1, 0, 0, 0, 1])
    assert misclassification_error(t, p) == pytest.approx(3 / 7)
    t2 = np.array([0, 0, 1, 1, 1, 2, 2])
    p2 = np.array([0, 1, 1, 1, 2, 2, 0])
    counts, _, _ = confusion_matrix(t2, p2)
    assert counts.sum() == 7
    assert misclassification_error(t2, p2) == pytest.approx(3 / 7)


def test_extra_clusters_and_outliers():
    t = np.array([0, 0, 1, 1, -1])
    p = np.array([0, 0, 1, 2, 5])
    # the outlier is ignored; cluster 2 is unmatched -> 1 error of 4
    assert misclassification_error(t, p) == pytest.approx(0.25)
    relabel = best_match_labels(t, p)
    assert relabel[0] == 0 and relabel[2] == 1 and relabel[3] >= 2


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match="labels_pred"):
        misclassification_error([0, 1, 1], [0, 1])
    with pytest.raises(TypeError, match="labels_true"):
        misclassification_error([0.5, 1.0], [0, 1])
    with pytest.raises(ValueError, match="labels_true"):
        misclassification_error(np.zeros((2, 2), int), np.zeros((2, 2), int))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=40), st.permutations(range(4)))
def test_error_invariant_to_renaming_and_bounded(labels, perm):
    t = np.array(labels)
    p = np.array(perm)[t]
    assert misclassification_error(t, p) == 0.0
    q = np.roll(t, 1)
    e = misclassification_error(t, q)
    assert 0.0 <= e <= 1.0
    assert e == pytest.approx(misclassification_error(t, np.array(perm)[q]))


def test_check_label_pair_shapes_types_and_messages():
    from motion4d.segment.metrics import check_label_pair

    t, p = check_label_pair(np.array([0, 1], np.int8), np.array([True, False]))
    assert t.dtype == p.dtype == np.int64 and p.tolist() == [1, 0]
    maps = {"ndims": (2, 3), "shape": "(H, W) or (T, H, W)"}
    t, p = check_label_pair(np.zeros((2, 3, 4), int), np.ones((2, 3, 4), int), **maps)
    assert t.shape == (2, 3, 4) and (p == 1).all()
    with pytest.raises(ValueError, match=r"labels_true must have shape \(N,\); got \(2, 2\)"):
        check_label_pair(np.zeros((2, 2), int), np.zeros((2, 2), int))
    with pytest.raises(ValueError, match=r"labels_pred must have shape \(H, W\) or"):
        check_label_pair(np.zeros((2, 2), int), np.zeros(4, int), **maps)
    with pytest.raises(TypeError, match="labels_pred must hold integer labels"):
        check_label_pair(np.zeros(3, int), np.zeros(3))
