"""The frames folder: complete frames in camera order, a dropped frame skipped and counted, and every bad folder
refused with the file, the problem and the fix."""
import os

import cv2
import numpy as np
import pytest

from mocap.optical.cameras import Camera
from mocap.optical.frames import FrameFolder, FrameFolderError, encode_png, frame_path, write_frame


def _cam(name, width=8, height=6):
    return Camera(name, width, height, np.array([[10.0, 0, 4], [0, 10, 3], [0, 0, 1]]), np.zeros(5), np.eye(3),
                  np.zeros(3))


def _fill(root, names=("a", "b"), frames=3, shape=(6, 8)):
    for index in range(frames):
        for k, name in enumerate(names):
            write_frame(root, name, index, np.full(shape, index * 10 + k, dtype=np.uint8))


def test_frames_come_in_camera_order(tmp_path):
    _fill(tmp_path)
    folder = FrameFolder(tmp_path, [_cam("b"), _cam("a")])
    assert folder.indices == [0, 1, 2] and folder.frames == 3 == len(folder) and folder.skipped == 0
    b, a = folder.read(1)
    assert int(a[0, 0]) == 10 and int(b[0, 0]) == 11 and a.dtype == np.uint8 and a.shape == (6, 8)
    assert [index for index, _ in folder] == [0, 1, 2]


def test_a_frame_missing_in_one_camera_is_skipped_and_counted(tmp_path):
    _fill(tmp_path, frames=5)
    frame_path(tmp_path, "b", 3).unlink()
    frame_path(tmp_path, "a", 4).unlink()
    folder = FrameFolder(tmp_path, ["a", "b"])
    assert folder.indices == [0, 1, 2] and folder.skipped_indices == [3, 4] and folder.skipped == 2
    with pytest.raises(FrameFolderError, match="frame 3 of camera 'b' is missing; fix: read only the frames"):
        folder.read(3)


def test_other_files_are_ignored(tmp_path):
    _fill(tmp_path)
    (tmp_path / "a" / "notes.txt").write_text("x")
    (tmp_path / "a" / ".000001.png.abc.tmp").write_bytes(b"half")
    (tmp_path / "README").write_text("x")
    assert FrameFolder(tmp_path, ["a", "b"]).indices == [0, 1, 2]


def test_a_frame_name_that_frame_path_would_not_give_is_ignored(tmp_path):
    _fill(tmp_path)
    (tmp_path / "a" / "0000007.png").write_bytes(encode_png(np.zeros((6, 8), dtype=np.uint8)))
    (tmp_path / "b" / "0000007.png").write_bytes(encode_png(np.zeros((6, 8), dtype=np.uint8)))
    folder = FrameFolder(tmp_path, ["a", "b"])
    assert folder.indices == [0, 1, 2] and folder.skipped == 0
    assert [image.shape for _, images in folder for image in images] == [(6, 8)] * 6   # every listed frame reads


def test_a_folder_that_cannot_be_listed_is_a_frame_folder_error(tmp_path, monkeypatch):
    _fill(tmp_path)
    real = os.listdir

    def listdir(path):
        if str(path).endswith("b"):
            raise PermissionError(13, "Permission denied")
        return real(path)

    monkeypatch.setattr(os, "listdir", listdir)
    with pytest.raises(FrameFolderError, match=r"camera 'b': the folder cannot be listed \(Permission denied\)"):
        FrameFolder(tmp_path, ["a", "b"])


def test_images_of_an_odd_shape_are_refused_and_single_channel_is_grey(tmp_path):
    from mocap.optical.frames import _grey8
    with pytest.raises(FrameFolderError, match=r"an image of shape \(6, 8, 2\)"):
        _grey8(tmp_path / "x.png", np.zeros((6, 8, 2), dtype=np.uint8))
    with pytest.raises(FrameFolderError, match="an image of shape"):
        _grey8(tmp_path / "x.png", np.zeros(6, dtype=np.uint8))
    assert _grey8(tmp_path / "x.png", np.zeros((6, 8, 1), dtype=np.uint8)).shape == (6, 8)


def test_missing_camera_folder_names_the_camera_and_the_folder(tmp_path):
    _fill(tmp_path)
    with pytest.raises(FrameFolderError) as err:
        FrameFolder(tmp_path, ["a", "c"])
    assert str(err.value).startswith(f"{tmp_path / 'c'}: camera 'c': no such folder (found: a, b); fix: ")


def test_missing_root_and_empty_camera(tmp_path):
    with pytest.raises(FrameFolderError, match="no such folder; fix: give the folder"):
        FrameFolder(tmp_path / "nope", ["a"])
    (tmp_path / "a").mkdir()
    with pytest.raises(FrameFolderError, match=r"camera 'a': no frames"):
        FrameFolder(tmp_path, ["a"])


def test_a_frame_of_another_size_names_file_sizes_and_fix(tmp_path):
    _fill(tmp_path)
    write_frame(tmp_path, "b", 2, np.zeros((5, 8), dtype=np.uint8))
    folder = FrameFolder(tmp_path, [_cam("a"), _cam("b")])
    with pytest.raises(FrameFolderError) as err:
        folder.read(2)
    message = str(err.value)
    assert message.startswith(f"{frame_path(tmp_path, 'b', 2)}: size 8×5, expected 8×6 (camera 'b' in the camera "
                              "file); fix: ")
    # with names only, the camera's first frame read sets the size
    names_only = FrameFolder(tmp_path, ["a", "b"])
    names_only.read(0)
    with pytest.raises(FrameFolderError, match="expected 8×6 \\(camera 'b' in its first frame\\)"):
        names_only.read(2)
    # the camera file's size is checked from the first frame on
    with pytest.raises(FrameFolderError, match="size 8×6, expected 16×6"):
        FrameFolder(tmp_path, [_cam("a", width=16), _cam("b")]).read(0)


def test_unreadable_and_non_8_bit_frames(tmp_path):
    _fill(tmp_path)
    frame_path(tmp_path, "a", 1).write_bytes(b"not a png")
    cv2.imwrite(str(frame_path(tmp_path, "b", 2)), np.zeros((6, 8), dtype=np.uint16))
    folder = FrameFolder(tmp_path, ["a", "b"])
    with pytest.raises(FrameFolderError, match="cannot be read as an image"):
        folder.read(1)
    with pytest.raises(FrameFolderError, match="uint16 pixels; fix: save the frames as 8-bit grey"):
        folder.read(2)


def test_colour_frames_are_read_as_grey(tmp_path):
    _fill(tmp_path)
    cv2.imwrite(str(frame_path(tmp_path, "a", 0)), np.full((6, 8, 3), 77, dtype=np.uint8))
    assert FrameFolder(tmp_path, ["a", "b"]).read(0)[0].shape == (6, 8)


def test_write_frame_is_atomic_and_round_trips(tmp_path):
    image = np.random.default_rng(0).integers(0, 256, size=(6, 8), dtype=np.uint8)
    path = write_frame(tmp_path, "a", 7, image)
    assert path == tmp_path / "a" / "000007.png"
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), image)
    write_frame(tmp_path, "a", 7, encode_png(image[::-1].copy()))
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), image[::-1])
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["000007.png"]
    with pytest.raises(ValueError, match="uint8"):
        write_frame(tmp_path, "a", 8, image.astype(float))
