"""The viewer's video file (services.viewer.video) read back with PyAV: the padded size, the
frame count and rate, H.264 in yuv420p with the encoder's settings, the index up front, the
pixels, and the same frames giving the same bytes."""

from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from common.render import MapFrame, Scene, render_map
from services.viewer.video import VideoFile
from worlds import load_world

RED = (0, 0, 255)  # BGR


def write(path: Path, size: tuple[int, int], frames: int, fps: float = 30.0) -> VideoFile:
    width, height = size
    video = VideoFile(path, fps, size)
    for k in range(frames):
        image = np.zeros((height, width, 3), dtype=np.uint8)
        image[:] = RED
        image[: height // 2, : width // 2] = (255, 0, 0) if k % 2 else (0, 255, 0)
        video.write(image)
    video.close()
    return video


def test_an_odd_size_is_padded_to_even_with_white_and_every_frame_is_kept(tmp_path):
    path = tmp_path / "odd.mp4"
    video = write(path, (65, 49), 5)
    assert video.padded == (66, 50) and video.frames == 5
    with av.open(str(path)) as container:
        (stream,) = container.streams.video
        assert stream.codec_context.name == "h264"
        assert (stream.width, stream.height) == (66, 50)
        assert stream.codec_context.pix_fmt == "yuv420p"
        assert stream.average_rate == 30
        luma = [frame.to_ndarray(format="gray") for frame in container.decode(video=0)]
        container.seek(0)
        colour = [frame.to_ndarray(format="bgr24") for frame in container.decode(video=0)]
    assert len(luma) == 5
    # the red image is dark in luma (about 81), the white padding column and row bright (235)
    assert luma[0][30, 40] < 120 and luma[0][30, 65] > 200 and luma[0][49, 40] > 200
    assert np.abs(colour[0][30, 40].astype(int) - RED).max() <= 10
    # the frames in their order: the top-left quarter green, then blue
    assert colour[0][5, 5][1] > 200 and colour[1][5, 5][0] > 200


def test_an_even_size_is_kept_and_the_rate_is_a_fraction(tmp_path):
    path = tmp_path / "even.mp4"
    video = write(path, (64, 48), 3, fps=29.97)
    assert video.padded == (64, 48)
    with av.open(str(path)) as container:
        (stream,) = container.streams.video
        assert (stream.width, stream.height) == (64, 48)
        assert stream.average_rate == Fraction(2997, 100)
        assert sum(1 for _ in container.decode(video=0)) == 3


def test_the_index_comes_first_and_the_encoder_runs_as_set(tmp_path):
    path = tmp_path / "fast.mp4"
    write(path, (32, 32), 2)
    data = path.read_bytes()
    assert 0 <= data.find(b"moov") < data.find(b"mdat")  # +faststart: playable while loading
    # x264 writes its settings into the stream: crf 23, one thread, no macroblock tree, and
    # the "fast" preset's ref=2, subme=6, me=hex
    settings = (b"crf=23.0", b"threads=1", b"mbtree=0", b"ref=2", b"subme=6", b"me=hex", b"rc=crf")
    for setting in settings:
        assert setting in data, setting


def test_the_same_frames_give_the_same_file(tmp_path):
    write(tmp_path / "a.mp4", (65, 49), 4)
    write(tmp_path / "b.mp4", (65, 49), 4)
    assert (tmp_path / "a.mp4").read_bytes() == (tmp_path / "b.mp4").read_bytes()


@pytest.mark.parametrize("where", ["missing/run.mp4", "."])
def test_a_path_that_cannot_be_written_is_refused_at_once(tmp_path, where):
    path = tmp_path / where  # a folder that is not there, and a folder itself
    with pytest.raises(ValueError, match=f"cannot write {path}"):
        VideoFile(path, 10.0, (64, 48))


def stir(rng, sizes):
    # arrays of these sizes filled with noise, all held, then freed: the heap left otherwise
    held = [rng.integers(0, 255, size=int(size), dtype=np.uint8) for size in sizes]
    return len(held)


def test_the_same_map_frames_give_the_same_file_whatever_the_heap_held(tmp_path):
    # the viewer's own frames (the hospital's map, 720 px wide, the robot moving), encoded
    # again and again with the heap stirred in between: with its macroblock-tree rate control
    # on, x264 gave one of a few files for the same frames
    world = load_world("hospital")
    frame = MapFrame.around(world, 720)
    assert world.sim.start is not None
    x, y = world.sim.start.x, world.sim.start.y
    images = [
        render_map(Scene(world=world, truth=(x + 0.3 * k, y, 0.1 * k)), frame) for k in range(40)
    ]
    rng = np.random.default_rng(0)
    for image in images:  # grain, as a camera's: the encoder has more to weigh
        image[:] = np.clip(image + rng.integers(-8, 9, image.shape), 0, 255)
    files = set()
    for run in range(8):
        stir(rng, rng.integers(1e3, 3e6, 30))
        video = VideoFile(tmp_path / f"{run}.mp4", 10.0, frame.size)
        for image in images:
            video.write(image)
            stir(rng, [200_000] * (run % 3))
        video.close()
        files.add((tmp_path / f"{run}.mp4").read_bytes())
    assert len(files) == 1
