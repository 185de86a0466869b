"""Tracking metrics against hand-computed boxes; ground-truth parsing."""

import numpy as np
import pytest

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.fusion.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS, box_metrics
from vibrotrack.pipeline.io.boxes import read_boxes, write_boxes

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent


def test_hand_computed_boxes():
    gt = [[5, 5, 10, 10], [0, 0, 20, 10], [100, 100, 10, 10], [2, 3, 4, 5]]
    pred = [[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [2, 3, 4, 5]]
    m = box_metrics(pred, gt)
    # frame 0: overlap 5x5 = 25 of 100 and 100
    np.testing.assert_allclose(m.pv, [0.25, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(m.rv, [0.25, 0.5, 0.0, 1.0])
    np.testing.assert_allclose(m.fmv, [0.25, 2 * 0.5 / 1.5, 0.0, 1.0])
    np.testing.assert_allclose(m.iou, [25 / 175, 0.5, 0.0, 1.0])
    np.testing.assert_allclose(m.rspev, [np.hypot(5, 5), 0.0, np.hypot(100, 100), 0.0])
    # centres: (10,10) vs (5,5); (10,5) vs (5,5); (105,105) vs (5,5); equal
    np.testing.assert_allclose(m.center_error, [np.hypot(5, 5), 5.0, np.hypot(100, 100), 0.0])
    assert m.mean_fmv == pytest.approx((0.25 + 2 / 3 + 0 + 1) / 4)
    assert m.mean_rspev == pytest.approx((np.hypot(5, 5) + np.hypot(100, 100)) / 4)


def test_success_and_precision_curves():
    # IoUs 1, 0.5, 25/175 (~0.143), 0
    gt = [[0, 0, 10, 10], [0, 0, 20, 10], [5, 5, 10, 10], [100, 100, 10, 10]]
    pred = [[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10]]
    m = box_metrics(pred, gt)
    iou = np.array([1.0, 0.5, 25 / 175, 0.0])
    want = [(iou > th).mean() for th in np.linspace(0, 1, 21)]
    np.testing.assert_allclose(m.success, want)
    assert SUCCESS_THRESHOLDS.size == 21
    assert m.success[0] == 0.75  # IoU > 0: three frames
    assert m.success[10] == 0.25  # IoU > 0.5: only the exact one (0.5 itself does not count)
    assert m.auc == pytest.approx(np.mean(want))
    # centre errors 0, 5, 7.07, 141.4 -> within 20 px: 3 of 4
    assert m.precision_20 == 0.75
    assert m.precision[0] == 0.25
    assert m.precision[PRECISION_THRESHOLDS.size - 1] == 0.75


def test_missing_groundtruth_frames_are_excluded():
    gt = [[0, 0, 10, 10], [np.nan, np.nan, np.nan, np.nan], [0, 0, 0, 0], [0, 0, 10, 10]]
    pred = [[0, 0, 10, 10], [3, 3, 10, 10], [50, 50, 10, 10], [10, 0, 10, 10]]
    m = box_metrics(pred, gt)
    np.testing.assert_array_equal(m.valid, [True, False, False, True])
    assert np.isnan(m.rspev[1]) and np.isnan(m.fmv[2])
    assert m.mean_rspev == pytest.approx(5.0)
    assert m.mean_fmv == pytest.approx(0.5)
    s = m.summary()
    assert s["frames"] == 4 and s["frames_with_groundtruth"] == 2
    assert s["success_auc"] == pytest.approx(m.auc)


def test_no_valid_groundtruth_summary_is_none_not_nan():
    m = box_metrics([[0, 0, 5, 5]], [[0, 0, 0, 0]])
    s = m.summary()
    assert s["rspev"] is None and s["success_auc"] is None


def test_zero_area_prediction():
    m = box_metrics([[0, 0, 0, 0]], [[0, 0, 10, 10]])
    assert m.pv[0] == 0 and m.rv[0] == 0 and m.fmv[0] == 0 and m.iou[0] == 0


def test_metric_input_errors():
    with pytest.raises(ValueError, match="one box per frame"):
        box_metrics(np.zeros((3, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        box_metrics(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        box_metrics([[np.nan, 0, 1, 1]], [[0, 0, 1, 1]])
    with pytest.raises(ValueError, match=">= 0"):
        box_metrics([[0, 0, -1, 1]], [[0, 0, 1, 1]])


def test_read_boxes_commas_whitespace(tmp_path):
    p = tmp_path / "groundtruth.txt"
    p.write_text("1,2,3,4\n\n5 6\t7 8\n# comment\n9.5, 10 ,11,12\nNaN,NaN,NaN,NaN\n")
    b = read_boxes(p)
    assert b.shape == (4, 4)
    np.testing.assert_array_equal(b[:3], [[1, 2, 3, 4], [5, 6, 7, 8], [9.5, 10, 11, 12]])
    assert np.isnan(b[3]).all()


def test_write_read_roundtrip(tmp_path):
    boxes = np.array([[1.25, 2, 30, 40], [0.5, 0.125, 3, 4]])
    write_boxes(tmp_path / "b.txt", boxes)
    lines = (tmp_path / "b.txt").read_text().splitlines()
    assert lines[0] == "1.25,2,30,40"
    np.testing.assert_allclose(read_boxes(tmp_path / "b.txt"), np.round(boxes, 2))


@pytest.mark.parametrize("text, msg", [("1,2,3\n", "4 numbers"), ("1,2,3,x\n", "not four numbers"),
                                       ("\n\n", "no boxes")])
def test_read_boxes_bad(tmp_path, text, msg):
    p = tmp_path / "gt.txt"
    p.write_text(text)
    with pytest.raises(InputError, match=msg):
        read_boxes(p)


def test_read_boxes_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_boxes(tmp_path / "nope.txt")
