"""Sub-command ``segment``: dense motion segmentation of a video into label maps."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    import numpy as np

from motion4d.cli.app import (
    FramesOption,
    ListMethodsOption,
    StartOption,
    UserError,
    app,
    check_output_dir,
    describe_range,
    open_video,
    print_methods,
    progress_iter,
    require_output,
    require_video,
)


def _palette(num: int) -> np.ndarray:
    """Distinct RGB colours (uint8) for labels 0..num-1; background is dark grey."""
    import numpy as np

    golden = 0.618033988749895
    out = np.zeros((max(num, 1), 3), np.float64)
    out[0] = (0.25, 0.25, 0.25)
    for k in range(1, num):
        hue = (k * golden) % 1.0
        i = int(hue * 6)
        f = hue * 6 - i
        p, q, t = 0.15, 1 - 0.85 * f, 0.15 + 0.85 * f
        out[k] = [(1, t, p), (q, 1, p), (p, 1, t), (p, q, 1), (t, p, 1), (1, p, q)][i % 6]
    return (out * 255).astype(np.uint8)


def overlay_labels(frame: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Blend a colour per layer over a frame, with layer boundaries drawn white.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
    labels : ndarray of shape (H, W), int (-1 = unlabelled, left as is)

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
    """
    import numpy as np

    lab = np.asarray(labels)
    pal = _palette(int(lab.max()) + 1 if lab.max() >= 0 else 1)
    img = frame.astype(np.float32)
    colour = pal[np.maximum(lab, 0)].astype(np.float32)
    known = (lab >= 0)[..., None]
    out = np.where(known, 0.5 * img + 0.5 * colour, img)
    edge = np.zeros(lab.shape, bool)
    edge[:, 1:] |= lab[:, 1:] != lab[:, :-1]
    edge[1:, :] |= lab[1:, :] != lab[:-1, :]
    out[edge] = 255.0
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


@app.command("segment")
def segment_command(
    video: Annotated[
        str | None, typer.Argument(help="Video file, image folder or glob pattern.")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Output directory.")] = None,
    method: Annotated[
        str | None, typer.Option("--method", "-m", help="Segmentation method name.")
    ] = None,
    layers: Annotated[
        int | None,
        typer.Option(
            "--layers",
            "-k",
            help="Number of layers K including the background (labels 0..K-1); automatic "
            "by default.",
        ),
    ] = None,
    flow_method: Annotated[
        str | None, typer.Option("--flow-method", help="Optical flow method name.")
    ] = None,
    max_side: Annotated[
        int, typer.Option("--max-side", help="Process frames downsampled to this longer side.")
    ] = 640,
    start: StartOption = 0,
    num_frames: FramesOption = None,
    list_methods: ListMethodsOption = False,
) -> None:
    """Segment every pixel of a video into moving layers.

    ``--start`` and ``--frames`` choose the range of frames to read (labels_00000.png
    is frame ``--start`` of the video).

    Writes one PNG label map per frame (labels_NNNNN.png: 0 = background,
    1..K-1 = objects, 255 = unlabelled) and overlay.mp4.
    """
    from motion4d.io.labels import MAX_LABEL_LAYERS
    from motion4d.segment.video import VIDEO_METHODS, segment_video

    if list_methods:
        print_methods(VIDEO_METHODS)
        return
    name = VIDEO_METHODS.resolve(method)
    if flow_method is not None:
        from motion4d.flow import METHODS

        METHODS.resolve(flow_method)
    require_video(video)
    require_output(output)
    check_output_dir(output)
    if layers is not None and layers < 1:
        raise UserError(f"--layers must be >= 1; got {layers}")
    if layers is not None and layers > MAX_LABEL_LAYERS:
        raise UserError(
            f"--layers must be at most {MAX_LABEL_LAYERS} (PNG label maps); got {layers}"
        )
    if max_side < 8:
        raise UserError(f"--max-side must be >= 8; got {max_side}")

    from motion4d.io import VideoWriter, encode_label_map, resize_images, write_label_map

    # Two streaming passes: the segmentation holds the frames at their working size only
    # (`max_side`), the write pass decodes the video again and upsamples one label map at a
    # time, so memory does not grow with the frame size.
    reader = open_video(video, start, num_frames)
    count, finished = 0, False

    def counted():
        nonlocal count, finished
        for frame in progress_iter(reader, description="read", total=reader.frame_count):
            count += 1
            yield frame
        finished = True

    try:
        result = segment_video(
            counted(),
            method=name,
            num_layers=layers,
            flow_method=flow_method,
            max_side=max_side,
            full_resolution=False,
            progress=lambda it: progress_iter(it, description="flow", total=count - 1),
        )
    except ValueError:
        if finished and count < 2:
            raise UserError(
                f"{describe_range(video, start, num_frames)} has {count} frame(s); "
                "segmentation needs at least 2"
            ) from None
        raise
    labels, num_layers = result.labels, result.num_layers
    del result  # its flows are not written: the write pass holds the labels only
    encode_label_map(labels)  # fails before anything is written when the layers do not fit
    output.mkdir(exist_ok=True)
    written = 0
    with VideoWriter(output / "overlay.mp4", fps=reader.fps) as writer:
        frames = open_video(video, start, num_frames)
        for t, frame in enumerate(progress_iter(frames, description="write", total=count)):
            full = resize_images(labels[t][None], frame.shape[:2], nearest=True)[0]
            write_label_map(output / f"labels_{t:05d}.png", full)
            writer.write(overlay_labels(frame, full))
            written += 1
    if written != count:
        raise UserError(f"{video!r} gave {written} frames on the second read, {count} first")
    typer.echo(
        f"wrote {count} label maps ({num_layers} layers, method {name}) and overlay.mp4 to {output}"
    )
