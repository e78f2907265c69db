"""``crane-cosim animate``: one or more runs as a GIF (Pillow) or an MP4 (ffmpeg, fed raw RGBA
frames on its standard input), in real time by default.

A frame every 1/fps s of the animation shows the rows at speed/fps s of run time apart; each lane
shows its last row at or before that time (the rows are decimated, not interpolated), so a GIF
has duration * fps / speed + 1 frames.
"""
import math
import shutil
import subprocess
import sys
from pathlib import Path

from PIL import Image

from ..system import ConfigurationError
from .scene import Scene

FORMATS = (".gif", ".mp4")


def frame_times(duration, fps, speed):
    """The run times [s] of the frames: 0, speed/fps, ... up to ``duration``."""
    count = int(math.floor(duration * fps / speed + 1e-9)) + 1
    return [j * speed / fps for j in range(count)]


def check(out, fps, speed):
    """Refuse an output or a rate this command cannot write, before anything is drawn."""
    out = Path(out)
    problems = []
    if out.suffix.lower() not in FORMATS:
        given = out.suffix or "a file without an extension"
        problems.append(f"{out}: the animation is written as {' or '.join(FORMATS)}, not {given}")
    elif out.suffix.lower() == ".mp4" and shutil.which("ffmpeg") is None:
        problems.append(f"{out}: an MP4 needs ffmpeg on PATH, which this machine lacks (Debian: apt-get install "
                        "ffmpeg); or write a .gif, which needs nothing more")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 100):
        problems.append(f"--fps {fps!r}: expected frames per second in (0, 100]")
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        problems.append(f"--speed {speed!r}: expected a factor > 0 (1 is real time, 2 twice as fast)")
    if problems:
        raise ConfigurationError(problems)


def progress_bar(done, total, stream=sys.stderr):
    """A bar on ``stream`` that fills as frames are written: redrawn in place on a terminal, a
    line at each quarter elsewhere (a log)."""
    width = 30
    filled = int(width * done / total)
    if stream.isatty():
        if filled != int(width * (done - 1) / total) or done in (1, total):
            stream.write(f"\r  frames {done:5d}/{total} [{'#' * filled}{'.' * (width - filled)}]")
            stream.write("\n" if done == total else "")
    elif done == total or int(4 * done / total) != int(4 * (done - 1) / total):
        stream.write(f"  frames {done:5d}/{total}\n")
    stream.flush()


def write(runs, out, fps=20, speed=1.0, width=6.4, dpi=100, progress=None):
    """Write the animation of ``runs`` (``cosim.view.runs.Run``) to ``out`` (.gif or .mp4);
    returns the number of frames. The file appears whole or not at all."""
    check(out, fps, speed)
    out = Path(out)
    scene = Scene(runs, width=width, dpi=dpi)
    start = min(r.time[0] for r in runs)
    times = [start + t for t in frame_times(scene.duration(), fps, speed)]
    partial = out.with_name(f"{out.stem}.part{out.suffix}")
    out.parent.mkdir(parents=True, exist_ok=True)
    save = _gif if out.suffix.lower() == ".gif" else _mp4
    try:
        save(_counted(scene.frames(times), len(times), progress), partial, fps)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.replace(out)
    return len(times)


def _counted(frames, total, progress):
    for number, frame in enumerate(frames, start=1):
        yield frame
        if progress is not None:
            progress(number, total)


def _gif(frames, path, fps):
    """An endlessly looping GIF, every frame in one palette: the 256 colours a median cut finds in
    up to 8 evenly spaced frames (the scene's colours are few: its own and their antialiased
    blends), so each frame is a lookup, not a quantization of its own."""
    images = [Image.fromarray(frame[:, :, :3].copy()) for frame in frames]
    sample = images[::max(1, len(images) // 8)]
    width, height = images[0].size
    mosaic = Image.new("RGB", (width, height * len(sample)))
    for k, image in enumerate(sample):
        mosaic.paste(image, (0, k * height))
    palette = mosaic.quantize(256)
    indexed = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    indexed[0].save(path, format="GIF", save_all=True, append_images=indexed[1:], duration=int(1000 / fps), loop=0)


def _mp4(frames, path, fps):
    """H.264 in yuv420p, which every player takes (its sides padded to even pixels)."""
    process = None
    try:
        for frame in frames:
            if process is None:
                height, width = frame.shape[:2]
                process = subprocess.Popen(
                    [shutil.which("ffmpeg"), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
                     "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                     "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4", str(path)],
                    stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            process.stdin.write(frame.tobytes())
        process.stdin.close()
        error = process.stderr.read().decode(errors="replace").strip()
        if process.wait() != 0:
            raise ConfigurationError([f"{path}: ffmpeg failed (exit status {process.returncode}): {error}"])
    finally:
        if process is not None and process.poll() is None:
            process.kill()
            process.wait()
