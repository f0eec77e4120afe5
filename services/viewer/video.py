"""The viewer's video file: H.264 in MP4 through PyAV, which browsers play inline (OpenCV's
``mp4v`` writer gives MPEG-4 Part 2, which they do not).

Frames are BGR images of one size; an odd width or height is padded by one white column or row,
because H.264's 4:2:0 colour needs even sides. One encoder thread and no macroblock tree, so that
the same frames give the same file (a replay's video can be compared with the live one, frame
for frame).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import numpy as np


class VideoFile:
    """An H.264 MP4 at ``fps`` frames per second of ``size`` (width, height) pixels."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        width, height = size
        self.padded = (width + width % 2, height + height % 2)
        self.frames = 0
        try:
            path.open(
                "wb"
            ).close()  # PyAV opens the file lazily: a bad path fails here, not at close
            self._container = av.open(
                str(path), mode="w", format="mp4", options={"movflags": "+faststart"}
            )
        except (OSError, av.FFmpegError) as exc:
            raise ValueError(f"cannot write {path}: {exc}") from None
        rate = Fraction(fps).limit_denominator(1000)
        stream = self._container.add_stream("libx264", rate=rate)
        stream.width, stream.height = self.padded
        stream.pix_fmt = "yuv420p"
        # no macroblock tree: its lookahead gave one of a few files for the same frames,
        # depending on what the process's heap held before
        stream.codec_context.options = {
            "crf": "23",
            "preset": "fast",
            "threads": "1",
            "x264-params": "mbtree=0",
        }
        stream.codec_context.thread_count = 1
        self._stream = stream

    def write(self, image: np.ndarray) -> None:
        """Append one BGR frame (padded with white to even sides)."""
        height, width = image.shape[:2]
        pad_w, pad_h = self.padded[0] - width, self.padded[1] - height
        if pad_w or pad_h:
            image = np.pad(image, ((0, pad_h), (0, pad_w), (0, 0)), constant_values=255)
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="bgr24")
        frame.pts = self.frames
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        """Flush the encoder and finish the file."""
        for packet in self._stream.encode(None):
            self._container.mux(packet)
        self._container.close()
