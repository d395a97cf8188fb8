"""Camera source and node on a real MJPG video written here with cv2.VideoWriter, through
OpenCV and, for the node, a real node process over DDS."""
import numpy as np
import pytest

from owc_hw.camera_source import CameraConfig, CameraError, open_source
from ros_helpers import NodeProcess, spin_until

W, H, N = 160, 120, 12


def colour(k):
    """Frame k: a distinct uniform top half, a fixed bottom half (R, G, B)."""
    return (20 * k + 10, 240 - 15 * k, 60), (200, 40, 160)


def write_video(path, n=N):
    cv2 = pytest.importorskip("cv2")
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    assert writer.isOpened()
    for k in range(n):
        top, bottom = colour(k)
        rgb = np.zeros((H, W, 3), np.uint8)
        rgb[: H // 2], rgb[H // 2:] = top, bottom
        writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def frame_index(rgb):
    """Which frame this is, from its top half's red level (MJPG is lossy: nearest match)."""
    red = float(rgb[: H // 2 - 8, :, 0].mean())
    return int(np.argmin([abs(red - colour(k)[0][0]) for k in range(N)]))


def check_content(rgb, k):
    top, bottom = colour(k)
    assert np.abs(rgb[4: H // 2 - 8].reshape(-1, 3).mean(0) - top).max() < 6
    assert np.abs(rgb[H // 2 + 8:].reshape(-1, 3).mean(0) - bottom).max() < 6


# -- pure source -----------------------------------------------------------------------------
def test_file_source_reads_every_frame_in_order_then_loops(tmp_path):
    src = open_source(CameraConfig(str(write_video(tmp_path / "run.avi")), loop=True))
    frames = [src.read() for _ in range(N + 2)]
    assert all(f.shape == (H, W, 3) and f.dtype == np.uint8 for f in frames)
    for k, f in enumerate(frames[:N]):
        assert frame_index(f) == k
        check_content(f, k)
    assert [frame_index(f) for f in frames[N:]] == [0, 1]              # replayed
    src.close()


def test_file_source_without_loop_ends_with_clear_error_and_resizes(tmp_path):
    src = open_source(CameraConfig(str(write_video(tmp_path / "run.avi", 2)), 80, 60,
                                   loop=False))
    assert src.read().shape == (60, 80, 3) and src.read().shape == (60, 80, 3)
    with pytest.raises(CameraError, match="end of file"):
        src.read()


def test_image_sequence_source(tmp_path):
    cv2 = pytest.importorskip("cv2")
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"img_{k:03d}.png"), np.full((8, 16, 3), 50 * k, np.uint8))
    src = open_source(CameraConfig(str(tmp_path / "img_%03d.png"), loop=False))
    assert [int(src.read()[0, 0, 0]) for _ in range(3)] == [0, 50, 100]   # lossless


@pytest.mark.parametrize("source,match", [("/no/such/run.avi", "no such file"),
                                          ("picamera2", "picamera2")])
def test_bad_sources_fail_at_open(source, match):
    with pytest.raises(CameraError, match=match):
        open_source(CameraConfig(source))


def test_bad_config():
    with pytest.raises(ValueError, match="width/height"):
        CameraConfig("x.avi", 64, 0)


# -- node process ------------------------------------------------------------------------------
@pytest.mark.ros
def test_node_publishes_the_video_frames(ros_node, tmp_path):
    from sensor_msgs.msg import Image

    video = write_video(tmp_path / "run.avi")
    got = []
    ros_node.create_subscription(Image, "/robot2/camera/image", got.append, 50)
    proc = NodeProcess("owc_hw", "camera_node", namespace="/robot2", log_dir=tmp_path,
                       params={"source": str(video), "rate_hz": 20.0, "loop": True})
    try:
        assert spin_until(ros_node, lambda: len(got) >= N + 3, 20.0), proc.output()
    finally:
        rc = proc.stop()
    assert rc == 0, proc.log_path.read_text()
    m = got[0]
    assert (m.width, m.height, m.encoding, m.step, m.header.frame_id) == (W, H, "rgb8", W * 3,
                                                                           "camera")
    frames = [np.frombuffer(bytes(g.data), np.uint8).reshape(H, W, 3) for g in got]
    idx = [frame_index(f) for f in frames]
    start = idx[0]                           # late joiners may miss the first frames
    assert idx[: N - start] == list(range(start, N))
    assert idx[N - start] == 0                                          # looped
    for f, k in zip(frames, idx):
        check_content(f, k)
    dt = (got[-1].header.stamp.sec + got[-1].header.stamp.nanosec * 1e-9
          - got[0].header.stamp.sec - got[0].header.stamp.nanosec * 1e-9) / (len(got) - 1)
    assert 0.03 < dt < 0.08                                             # ~20 Hz


@pytest.mark.ros
def test_node_with_bad_source_stops_at_start(ros_context, tmp_path):
    proc = NodeProcess("owc_hw", "camera_node", log_dir=tmp_path,
                       params={"source": str(tmp_path / "missing.avi")})
    assert proc.wait_exit(20) == 2
    out = proc.output()
    assert "source" in out and "missing.avi" in out and "no such file" in out, out


@pytest.mark.ros
def test_node_ends_cleanly_at_end_of_file_without_loop(ros_context, tmp_path):
    proc = NodeProcess("owc_hw", "camera_node", log_dir=tmp_path,
                       params={"source": str(write_video(tmp_path / "run.avi", 3)),
                               "rate_hz": 50.0, "loop": False})
    assert proc.wait_exit(20) == 0, proc.output()
