"""GelSight Mini driver: crop/resize, source resolution, recorded sources, stall detection."""

from __future__ import annotations

import time

import numpy as np
import pytest
from peers import Clock, eventually

from drivers.base import DeviceDisconnectedError, DeviceTimeoutError, StaleSensorError
from drivers.fakes.recorded_camera import synthetic_frames, write_image_folder, write_video
from drivers.gelsight_camera.config import GelSightConfig
from drivers.gelsight_camera.driver import GelSightMini
from drivers.gelsight_camera.processing import crop_and_resize
from drivers.gelsight_camera.source import SourceNotFoundError, resolve_source

RAW_SIZE = (410, 308)  # a quarter of the Mini's 3280 x 2464 in each direction, same aspect


@pytest.fixture(scope="module")
def frames():
    return synthetic_frames(12, size_px=RAW_SIZE, border_fraction=0.15, seed=3)


@pytest.fixture(scope="module")
def video(tmp_path_factory, frames):
    return write_video(tmp_path_factory.mktemp("rec") / "session.avi", frames)


def make_camera(source, clock, **overrides: object) -> GelSightMini:
    settings = {"source": str(source), "discard_frames": 0, "pace": False,
                "open_timeout_s": 2.0, "stale_after_s": 0.2}
    settings.update(overrides)
    return GelSightMini(GelSightConfig.parse(settings), now=clock)


# ----------------------------------------------------------------------------- processing


def test_crop_removes_the_border_and_resizes():
    image = np.zeros((2464, 3280, 3), np.uint8)
    dy, dx = round(2464 * 0.15), round(3280 * 0.15)
    image[dy:-dy, dx:-dx] = 200  # the gel; the border stays black
    out = crop_and_resize(image, border_fraction=0.15, size_px=(320, 240))
    assert out.shape == (240, 320, 3) and out.dtype == np.uint8
    assert out.min() == 200  # not a single border pixel survived
    narrower = crop_and_resize(image, border_fraction=0.10, size_px=(320, 240))
    assert narrower.min() == 0  # a smaller crop keeps some of the border


def test_crop_legacy_variant_and_errors():
    image = np.arange(70 * 70 * 3, dtype=np.uint8).reshape(70, 70, 3)
    out = crop_and_resize(image, border_fraction=1 / 7, size_px=(50, 48), extra_top_px=2)
    expected_top = image[12, 10]  # 70/7 = 10 rows plus 2 extra
    assert out.shape == (48, 50, 3)
    assert np.array_equal(out[0, 0], expected_top)
    with pytest.raises(ValueError, match="H x W x 3"):
        crop_and_resize(image[..., 0], border_fraction=0.1, size_px=(32, 24))
    with pytest.raises(ValueError, match="leaves nothing"):
        crop_and_resize(image, border_fraction=0.49, size_px=(32, 24), extra_top_px=5)


# ----------------------------------------------------------------------------- sources


def test_by_id_name_picks_the_capture_node(tmp_path):
    for name in ("usb-Arducam_GelSight_Mini_R0B_2BNN-4ZE7-video-index1",
                 "usb-Arducam_GelSight_Mini_R0B_2BNN-4ZE7-video-index0",
                 "usb-Logitech_Webcam-video-index0"):
        (tmp_path / name).touch()
    resolved = resolve_source("GelSight_Mini", by_id_dir=str(tmp_path))
    assert resolved.kind == "device"
    assert str(resolved.target).endswith("GelSight_Mini_R0B_2BNN-4ZE7-video-index0")
    with pytest.raises(SourceNotFoundError, match=r"available: .*Logitech"):
        resolve_source("DIGIT", by_id_dir=str(tmp_path))


def test_metadata_node_path_is_replaced_by_the_capture_node(tmp_path):
    from drivers.gelsight_camera import source as src
    index1 = tmp_path / "usb-GelSight_Mini-video-index1"
    index0 = tmp_path / "usb-GelSight_Mini-video-index0"
    index0.touch()
    assert src._capture_node(index1) == index0


def test_dev_video_metadata_node_is_replaced_via_sysfs(tmp_path):
    sysfs = tmp_path / "video4linux"
    usb = tmp_path / "usb1"
    usb.mkdir()
    for node, index in (("video0", "0"), ("video1", "1")):
        (sysfs / node).mkdir(parents=True)
        (sysfs / node / "index").write_text(f"{index}\n")
        (sysfs / node / "device").symlink_to(usb)
    resolved = resolve_source("/dev/video1", sysfs_dir=str(sysfs))
    assert resolved.target == "/dev/video0"
    assert resolve_source("/dev/video0", sysfs_dir=str(sysfs)).target == "/dev/video0"


def test_source_kinds(tmp_path, video, frames):
    assert resolve_source(2).target == 2
    assert resolve_source(str(video)).kind == "file"
    folder = write_image_folder(tmp_path / "imgs", frames[:3])
    assert resolve_source(str(folder)).kind == "folder"
    assert resolve_source("/dev/video0").kind == "device"
    with pytest.raises(SourceNotFoundError, match="no such file"):
        resolve_source(str(tmp_path / "missing.avi"))


# ----------------------------------------------------------------------------- driver


def test_video_replay_delivers_processed_frames(video):
    clock = Clock()
    camera = make_camera(video, clock, discard_frames=2)
    camera.connect()
    try:
        assert eventually(lambda: camera.describe()["frames"] == 10)  # 12 minus 2 discarded
        frame = camera.latest()
        assert frame.image.shape == (240, 320, 3) and frame.image.dtype == np.uint8
        assert frame.frame_number == 9 and frame.timestamp_s == 0.0
        assert not frame.image.flags.writeable
        assert frame.image.min() > 20  # the black border was cropped away
        assert camera.describe()["raw_shape"] == (RAW_SIZE[1], RAW_SIZE[0], 3)
        assert camera.resolution == (320, 240) and camera.mm_per_px == pytest.approx(0.0634)
    finally:
        camera.close()


def test_stalled_source_is_detected_on_tree_time(video):
    clock = Clock()
    camera = make_camera(video, clock)
    camera.connect()
    try:
        assert eventually(lambda: camera.describe()["frames"] == 12)
        clock.t = 0.15
        assert camera.latest().frame_number == 11  # younger than stale_after_s
        clock.t = 0.25
        with pytest.raises(StaleSensorError, match=r"0\.250 s old"):
            camera.latest()
    finally:
        camera.close()


def test_image_folder_and_looping(tmp_path, frames):
    folder = write_image_folder(tmp_path / "session", frames[:4])
    clock = Clock()
    camera = make_camera(folder, clock, loop=True, pace=True, fps=200.0)
    camera.connect()
    try:
        assert eventually(lambda: camera.describe()["frames"] >= 10)  # more than it holds
        assert camera.describe()["kind"] == "folder"
    finally:
        camera.close()


def test_pacing_replays_at_the_nominal_rate(video):
    camera = make_camera(video, Clock(), pace=True, fps=50.0)
    camera.connect()
    try:
        time.sleep(0.1)
        # 12 frames at 50 fps take 0.24 s: far from all of them arrived after 0.1 s.
        assert camera.describe()["frames"] < 12
    finally:
        camera.close()


def test_missing_or_empty_sources_fail_typed(tmp_path):
    with pytest.raises(DeviceDisconnectedError, match="no such file"):
        make_camera(tmp_path / "nothing.avi", Clock()).connect()
    (tmp_path / "empty").mkdir()
    with pytest.raises(DeviceDisconnectedError, match="cannot open"):
        make_camera(tmp_path / "empty", Clock()).connect()
    short = write_video(tmp_path / "short.avi", synthetic_frames(2, size_px=(64, 48)))
    start = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match="no frame"):
        make_camera(short, Clock(), discard_frames=5, open_timeout_s=0.3).connect()
    assert time.monotonic() - start < 0.3 + 0.5


def test_latest_before_connect_is_stale(video):
    with pytest.raises(StaleSensorError, match="no frame yet"):
        make_camera(video, Clock()).latest()


@pytest.mark.parametrize(("key", "value"), [("source", -1), ("crop_fraction", 0.5),
                                            ("fourcc", "MJPEG"), ("fps", 0), ("sorce", 0)])
def test_config_errors_name_the_key(key, value):
    settings = {"source": 0, key: value}
    with pytest.raises(ValueError, match=f"real.tactile.{key}"):
        GelSightConfig.parse(settings, "real.tactile")
