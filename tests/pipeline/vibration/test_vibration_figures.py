"""Figures of the localiser: the map panels follow the frames' aspect ratio and fill the page."""

import numpy as np
import pytest

from vibrotrack.pipeline.vibration.figures import (_upscaled_bgr, frame_label, panel_grid, panel_layout, trajectory,
                                                  trajectory_figsize)

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent


def _maps(H, W, n=5, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:H, :W]
    out = {}
    for k in range(n):
        blob = np.exp(-((xx - W * (0.2 + 0.15 * k)) ** 2 + (yy - H * (0.2 + 0.15 * k)) ** 2) / (2 * (min(H, W) / 6) ** 2))
        out[100 + 50 * k] = {"I": 60 + 120 * rng.random((H, W)), "K": 80 * blob, "G": 60 * blob, "ratio": 0.9 * blob,
                             "V": (blob > 0.5).astype(np.float32)}
    return out


@pytest.mark.parametrize("shape, orientation, grid", [
    ((96, 128), "rows", (5, 5)),      # square-ish: the paper's grid, one row per map, one column per frame
    ((40, 640), "rows", (25, 1)),     # wide strips: one above the other
    ((640, 40), "columns", (1, 25)),  # tall strips: side by side
])
def test_panel_layout_follows_the_aspect_ratio(shape, orientation, grid):
    lay = panel_layout(shape, 5)
    assert lay["orientation"] == orientation and (lay["rows"], lay["cols"]) == grid
    assert lay["square_ish"] == (shape == (96, 128))
    w, h = lay["figsize"]
    assert 0.4 < w / h < 2.5  # a page, not a strip
    assert w <= 13 and h <= 16


def test_wide_and_tall_maps_fill_the_figure(tmp_path):
    import matplotlib.pyplot as plt

    for H, W in [(40, 640), (640, 40)]:
        path = panel_grid(_maps(H, W), tmp_path / f"maps_{W}x{H}.png", fps=2000.0)
        img = plt.imread(path)
        rows, cols = img.shape[:2]
        assert (rows > cols) == (W > H)  # wide frames stack, tall frames line up
        ink = (img[..., :3].min(axis=2) < 0.9).mean()  # not-white pixels: the panels, not the margins
        assert ink > 0.4, (W, H, ink)


@pytest.mark.parametrize("H, W", [(96, 128), (192, 192), (128, 64)])
def test_paper_grid_rows_fill_the_figure(tmp_path, H, W):
    """The paper's grid (placed by hand): five rows of five panels, the panels most of the page and
    the rows as wide as the figure allows."""
    import matplotlib.pyplot as plt

    img = plt.imread(panel_grid(_maps(H, W), tmp_path / f"maps_{W}x{H}.png", fps=2000.0, title="a title"))
    rows, cols = img.shape[:2]
    ink = img[..., :3].min(axis=2) < 0.9
    assert ink.mean() > 0.5, ink.mean()
    # five rows of panels, each 5 W (plus gaps) wide and H high, so the page's shape follows the frames'
    assert rows <= 110 * 13 + 2 and 0.7 < (cols / rows) / (5 * 1.06 * W / (5 * H)) < 1.3
    assert ink[:, : cols // 2].any(axis=0).mean() > 0.8  # the panels (and their gaps) span the left half


def test_trajectory_figure_keeps_the_frame_aspect(tmp_path):
    import matplotlib.pyplot as plt

    for H, W in [(40, 640), (640, 40), (96, 96)]:
        w, h = trajectory_figsize((H, W))
        assert max(w, h) <= 8
        frame = np.zeros((H, W), np.uint8)
        tab = {"cx": np.linspace(5, W - 5, 20), "cy": np.linspace(5, H - 5, 20)}
        img = plt.imread(trajectory(tab, frame, tmp_path / f"t_{W}x{H}.png"))
        if W == H:
            assert abs(w - h) < 0.2
        else:
            assert (w > h) == (W > H) and (img.shape[1] > img.shape[0]) == (W > H)


@pytest.mark.parametrize("fps", [15000.0, 2000.0, 1000.0, 29.97, 123456.0])
def test_frame_labels_tell_neighbouring_frames_apart(fps):
    frames = [75, 76, 77, 1000, 1001]
    labels = [frame_label(f, fps) for f in frames]
    assert len(set(labels)) == len(frames), labels
    for f, label in zip(frames, labels):
        assert label.startswith("t = ") and label.endswith(" s")
        assert abs(float(label[4:-2]) - f / fps) <= 0.5 / fps  # rounded within half a frame interval


def test_frame_labels_have_the_digits_of_the_frame_interval():
    assert frame_label(75, 15000.0) == "t = 0.00500 s" and frame_label(5, 2000.0) == "t = 0.0025 s"
    assert frame_label(7, None) == "frame 7"


@pytest.mark.parametrize("scale", [1, 2, 3, 4])
@pytest.mark.parametrize("channels", [1, 3])
def test_overlay_frames_repeat_each_pixel_into_a_block(scale, channels):
    # the overlay video's frames: pixel repetition by an integer factor, RGB turned into OpenCV's BGR
    rng = np.random.default_rng(scale)
    shape = (37, 53) if channels == 1 else (37, 53, 3)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    rgb = np.repeat(img[..., None], 3, axis=2) if channels == 1 else img
    want = np.repeat(np.repeat(rgb[..., ::-1], scale, axis=0), scale, axis=1)
    np.testing.assert_array_equal(_upscaled_bgr(img, scale), want)
    out = np.zeros_like(want)
    assert _upscaled_bgr(img, scale, out) is out
    np.testing.assert_array_equal(out, want)
