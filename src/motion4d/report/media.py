"""Images and videos as data URIs, so a report page needs no other file and no network."""

from __future__ import annotations

import base64
import io
from collections.abc import Iterable

import numpy as np

__all__ = ["png_data_uri", "webm_data_uri"]


def _uint8(image: np.ndarray) -> np.ndarray:
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        arr = (np.clip(arr, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=2)
    return arr


def png_data_uri(image: np.ndarray) -> str:
    """Encode an (H, W) or (H, W, 3) RGB image (uint8 or float in [0, 1]) as a PNG data URI."""
    import cv2

    ok, buf = cv2.imencode(".png", _uint8(image)[..., ::-1])
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise ValueError("could not encode PNG")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def webm_data_uri(frames: Iterable[np.ndarray], *, fps: float = 10.0, max_side: int = 480) -> str:
    """Encode frames as a VP8 WebM video data URI (plays in every browser without plugins).

    Frames are downscaled so their longer side is at most `max_side` and cropped to even
    sizes, as the encoder needs.

    Raises
    ------
    ValueError
        If there are no frames.
    """
    import av
    import cv2

    buf = io.BytesIO()
    container = None
    stream = None
    count = 0
    for frame in frames:
        img = _uint8(frame)
        h, w = img.shape[:2]
        scale = min(1.0, max_side / max(h, w))
        if scale < 1.0:
            img = cv2.resize(img, (int(w * scale), int(h * scale)), interpolation=cv2.INTER_AREA)
        h, w = (img.shape[0] // 2) * 2, (img.shape[1] // 2) * 2
        img = np.ascontiguousarray(img[:h, :w])
        if container is None:
            container = av.open(buf, mode="w", format="webm")
            stream = container.add_stream("libvpx", rate=max(1, round(fps)))
            stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
            stream.options = {"deadline": "realtime", "cpu-used": "8"}
            stream.bit_rate = 1_500_000
        for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            container.mux(packet)
        count += 1
    if container is None or count == 0:
        raise ValueError("no frames to encode")
    for packet in stream.encode():
        container.mux(packet)
    container.close()
    return "data:video/webm;base64," + base64.b64encode(buf.getvalue()).decode("ascii")
