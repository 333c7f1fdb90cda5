"""Streaming frames from videos (written here by cv2.VideoWriter) and image folders."""

from __future__ import annotations

import hashlib
import shutil

import cv2
import numpy as np
import pytest

from kfcore.io.frame_source import FolderFrames, VideoFrames, natural_key, open_frames

W, H = 64, 48


def frame(i: int) -> np.ndarray:
    """Frame ``i``: flat gray level (20 + 10 i) mod 230 with a white square whose column moves with i."""
    img = np.full((H, W), (20 + 10 * i) % 230, np.uint8)
    img[10:22, 4 + 3 * i: 16 + 3 * i] = 255
    return img


def write_video(path, n: int, *, size=(W, H)) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, size)
    assert writer.isOpened()
    for i in range(n):
        img = cv2.resize(frame(i), size)
        writer.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    writer.release()


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "walk.mp4"
    write_video(path, 12)
    return path


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    # Natural order: f2 before f10; mixed suffixes and cases are all images.
    names = ["f0.png", "f1.PNG", "f2.bmp", "f3.tif", "f4.png", "f5.png", "f6.png", "f7.png",
             "f8.png", "f9.png", "f10.png", "f11.jpg"]
    for i, name in enumerate(names):
        assert cv2.imwrite(str(d / name), frame(i))
    (d / "notes.txt").write_text("not an image")
    (d / ".hidden.png").write_bytes(b"junk")
    return d


# -- folders --------------------------------------------------------------------------------
def test_natural_key_orders_numbers_by_value():
    names = ["img10.png", "img2.png", "img1.png", "IMG3.png", "img2b.png"]
    assert sorted(names, key=natural_key) == ["img1.png", "img2.png", "img2b.png", "IMG3.png",
                                              "img10.png"]


def test_folder_frames_in_natural_order(folder):
    src = open_frames(folder)
    assert isinstance(src, FolderFrames) and src.path == folder
    assert len(src) == 12 and src.n_frames == 12 and src.frame_size == (W, H)
    assert [p.name for p in src.files][:3] == ["f0.png", "f1.PNG", "f2.bmp"]
    assert [p.name for p in src.files][-2:] == ["f10.png", "f11.jpg"]
    frames = list(src)
    assert [i for i, _ in frames] == list(range(12))
    for i, img in frames:
        assert img.shape == (H, W) and img.dtype == np.uint8
        tol = 8 if i == 11 else 0  # the jpg is lossy
        assert np.abs(img.astype(int) - frame(i)).max() <= tol, i


def test_folder_iteration_is_lazy(folder, monkeypatch):
    src = open_frames(folder)
    decoded = []
    real = src._decode
    monkeypatch.setattr(src, "_decode", lambda f, **kw: decoded.append(f.name) or real(f, **kw))
    it = iter(src)
    next(it)
    next(it)
    assert decoded == ["f0.png", "f1.PNG"]


def test_folder_random_access_color_and_resize(folder):
    src = open_frames(folder)
    np.testing.assert_array_equal(src.read(10), frame(10))
    with pytest.raises(IndexError, match="frame 12 out of range"):
        src.read(12)
    with pytest.raises(ValueError, match="frame index must be an integer"):
        src.read(1.0)
    color = open_frames(folder, gray=False)
    img = color.read(4)
    assert img.shape == (H, W, 3) and (img == frame(4)[..., None]).all()
    small = open_frames(folder, resize=(32, 24))
    assert small.frame_size == (32, 24) and small.native_size == (W, H)
    np.testing.assert_array_equal(small.read(3), cv2.resize(frame(3), (32, 24),
                                                             interpolation=cv2.INTER_AREA))
    assert all(img.shape == (24, 32) for _i, img in small)


def test_folder_sha256(folder, tmp_path):
    a = open_frames(folder).sha256()
    assert len(a) == 64 and a == open_frames(folder).sha256()
    copy = shutil.copytree(folder, tmp_path / "copy")
    assert open_frames(copy).sha256() == a  # content, not location
    (copy / "notes.txt").write_text("changed")  # not an image: not part of the hash
    assert open_frames(copy).sha256() == a
    (copy / "f10.png").rename(copy / "f12.png")  # a renamed frame is another sequence
    assert open_frames(copy).sha256() != a
    other = shutil.copytree(folder, tmp_path / "other")
    assert cv2.imwrite(str(other / "f5.png"), frame(6))
    assert open_frames(other).sha256() != a


@pytest.mark.bad_input
def test_folder_of_different_sizes_names_the_first_offender(folder):
    assert cv2.imwrite(str(folder / "f7.png"), np.zeros((H + 2, W), np.uint8))
    assert cv2.imwrite(str(folder / "f9.png"), np.zeros((H, W + 1), np.uint8))
    with pytest.raises(ValueError, match=r"f7\.png: image is 64x50 but f0\.png \(the first image\) "
                                         r"is 64x48"):
        open_frames(folder)


@pytest.mark.bad_input
def test_folder_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such video file or image folder"):
        open_frames(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="folder has no images"):
        open_frames(empty)
    (empty / "readme.md").write_text("x")
    with pytest.raises(ValueError, match="folder has no images"):
        open_frames(empty)
    broken = tmp_path / "broken"
    broken.mkdir()
    assert cv2.imwrite(str(broken / "a.png"), frame(0))
    (broken / "b.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(ValueError, match=r"b\.png: not a readable image"):
        open_frames(broken)
    with pytest.raises(ValueError, match="resize must be"):
        open_frames(tmp_path / "broken", resize=(10,))
    with pytest.raises(ValueError, match="positive integers"):
        open_frames(tmp_path / "broken", resize=(10, 0))


def test_real_images_folder(real_pairs_dir):
    src = open_frames(real_pairs_dir)  # README.md in the folder is ignored
    assert len(src) == 6 and src.frame_size == (1288, 964)
    assert [p.name for p in src.files] == [f"pg{i}.png" for i in range(1, 7)]
    img = src.read(0)
    assert img.shape == (964, 1288) and img.dtype == np.uint8 and img.std() > 5
    small = open_frames(real_pairs_dir, resize=(322, 241))
    for i, img in small:
        assert img.shape == (241, 322)
    digest = hashlib.sha256()
    for p in src.files:
        digest.update(len(p.name.encode()).to_bytes(8, "little") + p.name.encode())
        digest.update(p.stat().st_size.to_bytes(8, "little") + p.read_bytes())
    assert src.sha256() == digest.hexdigest()


# -- videos -------------------------------------------------------------------------------
def test_video_frames(video):
    src = open_frames(video)
    assert isinstance(src, VideoFrames) and src.path == video
    assert len(src) == 12 and src.frame_size == (W, H) and src.fps == pytest.approx(10.0)
    frames = list(src)
    assert [i for i, _ in frames] == list(range(12))
    for i, img in frames:
        assert img.shape == (H, W) and img.dtype == np.uint8
        # mp4v is lossy: the gray level and the square's position survive.
        assert abs(float(np.median(img)) - (20 + 10 * i)) < 6, i
        cols = np.flatnonzero(img[16] > 200)
        assert abs(cols.mean() - (4 + 3 * i + 5.5)) < 1.5, i
    assert repr(src).startswith("VideoFrames(")


def test_video_random_access_matches_iteration(video):
    src = open_frames(video)
    frames = dict(iter(src))
    with src:
        for i in (5, 0, 11, 3, 4):  # seeks backwards and forwards, then reads on
            np.testing.assert_allclose(src.read(i).astype(float), frames[i].astype(float), atol=2)
        with pytest.raises(IndexError, match="out of range"):
            src.read(12)


def test_video_color_and_resize(video):
    src = open_frames(video, gray=False, resize=(32, 24))
    i, img = next(iter(src))
    assert i == 0 and img.shape == (24, 32, 3) and img.dtype == np.uint8


def test_video_is_streamed_not_loaded(tmp_path):
    """Iterating a 150-frame 320x240 video (34 MB decoded) never holds more than a few frames."""
    import tracemalloc

    path = tmp_path / "long.mp4"
    write_video(path, 150, size=(320, 240))
    src = open_frames(path)
    tracemalloc.start()
    try:
        count = 0
        for i, img in src:
            assert img.shape == (240, 320)
            count += 1
        _current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert count == 150
    assert peak < 10 * 320 * 240 * 3, peak  # numpy/OpenCV buffers are traced; 150 frames are not


def test_video_sha256_is_the_file_hash(video):
    assert open_frames(video).sha256() == hashlib.sha256(video.read_bytes()).hexdigest()


@pytest.mark.bad_input
def test_video_errors(tmp_path):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.mp4: file is empty"):
        open_frames(empty)
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"this is not a video at all" * 100)
    with pytest.raises(ValueError, match="garbage.mp4: (cannot open the video|video has no frames)"):
        open_frames(garbage)
    no_frames = tmp_path / "none.mp4"
    write_video(no_frames, 0)  # a valid container with no frames in it
    assert no_frames.stat().st_size > 0
    with pytest.raises(ValueError, match="none.mp4: (cannot open the video|video has no frames)"):
        open_frames(no_frames)
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(ValueError, match="notes.txt: (cannot open the video|video has no frames)"):
        open_frames(text)


# -- library chatter (issue 12, item 7): a bad frame is one line, a good one none --------------
def _png_chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _damaged_png(good: bytes) -> bytes:
    """``good`` with bytes of its image data flipped: libpng reports an IDAT CRC error."""
    data = bytearray(good)
    start = data.find(b"IDAT") + 8
    data[start:start + 40] = bytes(b ^ 0x5A for b in data[start:start + 40])
    return bytes(data)


def _png_with_a_bad_iccp(good: bytes) -> bytes:
    """``good`` with a truncated colour profile: libpng warns, the image still decodes."""
    import zlib

    end_of_ihdr = 8 + 25
    return good[:end_of_ihdr] + _png_chunk(b"iCCP", b"bogus\0\0" + zlib.compress(b"x" * 50)) \
        + good[end_of_ihdr:]


@pytest.mark.bad_input
def test_damaged_png_is_one_error_and_nothing_on_stderr(tmp_path, capfd):
    d = tmp_path / "frames"
    d.mkdir()
    good = cv2.imencode(".png", frame(1))[1].tobytes()
    (d / "0.png").write_bytes(good)
    (d / "1.png").write_bytes(_damaged_png(good))
    src = open_frames(d)
    with pytest.raises(ValueError) as info:
        list(src)
    message = str(info.value)
    assert message.startswith(f"{d / '1.png'}: not a readable image (libpng error: "), message
    assert "\n" not in message
    assert capfd.readouterr().err == ""


def test_library_warnings_of_a_readable_png_are_kept_off_stderr(tmp_path, capfd):
    from kfcore.io.frame_source import decode_image_quietly

    good = cv2.imencode(".png", frame(2))[1].tobytes()
    odd = _png_with_a_bad_iccp(good)
    img, messages = decode_image_quietly(np.frombuffer(odd, np.uint8), cv2.IMREAD_GRAYSCALE)
    np.testing.assert_array_equal(img, frame(2))
    assert messages.startswith("libpng warning: iCCP"), messages
    d = tmp_path / "frames"
    d.mkdir()
    (d / "0.png").write_bytes(odd)
    np.testing.assert_array_equal(open_frames(d).read(0), frame(2))
    assert capfd.readouterr().err == ""
    # stderr is itself again afterwards (file descriptor 2 restored)
    import os

    os.write(2, b"after\n")
    assert capfd.readouterr().err == "after\n"


@pytest.mark.bad_input
def test_truncated_video_is_one_error_and_nothing_on_stderr(tmp_path, capfd):
    whole = tmp_path / "whole.mp4"
    write_video(whole, 12)
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])   # no moov atom
    with pytest.raises(ValueError, match="cut.mp4: (cannot open the video|video has no frames)"):
        open_frames(cut)
    assert capfd.readouterr().err == ""
