# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Round trips and conventions of the dataset readers and writers."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from ihpe_ros.camera import ICVL_INTRINSICS, MSRA_INTRINSICS, NYU_INTRINSICS
from ihpe_ros.datasets import icvl, msra, nyu, results
from ihpe_ros.errors import DatasetFormatError, ImageDecodeError
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import ICVL16, MSRA21, NYU14

SHARED = Path(__file__).resolve().parents[1].parent / 'shared' / 'real'
PUBLISHED = SHARED / 'published_results'


def _hand_depth(rng, height=240, width=320, box=(100, 60, 180, 170)):
    depth = np.zeros((height, width), np.float32)
    left, top, right, bottom = box
    depth[top:bottom, left:right] = rng.uniform(300, 500, (bottom - top, right - left))
    depth[top + 5, left + 3] = 0.0  # a hole inside the box stays a hole
    return depth


def _msra_frame(rng, subject='3', gesture='IP', stretched=True):
    joints = rng.uniform(-80, 80, (21, 3)).astype(np.float32)
    joints[:, 2] += 400
    flags = rng.random(5) < 0.5 if stretched else None
    return LabelledFrame(depth_mm=_hand_depth(rng), intrinsics=MSRA_INTRINSICS, joints_mm=joints,
                         layout=MSRA21, stretched=flags, subject=subject, gesture=gesture)


# ----------------------------------------------------------------------------- MSRA15

def test_msra_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    frames = [_msra_frame(rng, subject='3', gesture='IP') for _ in range(3)]
    frames += [_msra_frame(rng, subject='P0', gesture='1') for _ in range(2)]
    with msra.MsraWriter(tmp_path) as writer:
        for frame in frames:
            writer.write(frame)
    assert (tmp_path / 'P3' / 'IP' / '000002_depth.bin').is_file()
    assert (tmp_path / 'P3' / 'IP' / 'stretched.txt').is_file()
    read = list(msra.iter_msra(tmp_path))
    # P0 comes before P3
    assert [f.name for f in read] == ['P0/1/000000_depth.bin', 'P0/1/000001_depth.bin'] + [
        f'P3/IP/{i:06d}_depth.bin' for i in range(3)]
    for original, back in zip(frames[3:] + frames[:3], read):
        assert back.depth_mm.dtype == np.float32 and back.depth_mm.shape == (240, 320)
        np.testing.assert_array_equal(back.depth_mm, original.depth_mm)
        np.testing.assert_array_equal(back.joints_mm, original.joints_mm)
        np.testing.assert_array_equal(back.stretched, original.stretched)
        assert back.subject == msra.msra_subject(original.subject)
        assert back.gesture == original.gesture
        assert back.intrinsics == MSRA_INTRINSICS


def test_msra_bin_header_and_tight_box(tmp_path):
    depth = np.zeros((240, 320), np.float32)
    depth[50:60, 70:90] = 400.0
    path = tmp_path / '000000_depth.bin'
    assert msra.write_msra_bin(path, depth) == (70, 50, 90, 60)
    header = np.fromfile(path, '<i4', 6)
    assert header.tolist() == [320, 240, 70, 50, 90, 60]
    assert path.stat().st_size == 24 + 4 * 20 * 10
    back, box = msra.read_msra_bin(path)
    assert box == (70, 50, 90, 60)
    np.testing.assert_array_equal(back, depth)


def test_msra_bin_mask_zeroes_outside_and_empty_frame(tmp_path):
    depth = np.full((240, 320), 900.0, np.float32)
    mask = np.zeros((240, 320), bool)
    mask[10:20, 30:35] = True
    assert msra.write_msra_bin(tmp_path / 'a.bin', depth, mask) == (30, 10, 35, 20)
    back, _ = msra.read_msra_bin(tmp_path / 'a.bin')
    np.testing.assert_array_equal(back, np.where(mask, depth, 0))
    assert msra.write_msra_bin(tmp_path / 'b.bin', np.zeros((240, 320))) == (0, 0, 0, 0)
    assert not msra.read_msra_bin(tmp_path / 'b.bin')[0].any()


def test_msra_bin_truncated_file_is_reported(tmp_path):
    path = tmp_path / 'x.bin'
    msra.write_msra_bin(path, _hand_depth(np.random.default_rng(1)))
    path.write_bytes(path.read_bytes()[:-4])
    with pytest.raises(DatasetFormatError, match='needs .* bytes'):
        msra.read_msra_bin(path)


def test_msra_joint_file_axis_convention(tmp_path):
    # MSRA's joint.txt has y up and z negative: a point 400 mm in front of the camera, above
    # its centre, is written (x, +y, -400); in the optical frame it is (x, -y, +400).
    line = ' '.join(['10 20 -400'] * 21)
    (tmp_path / 'joint.txt').write_text(f'1\n{line}\n')
    joints = msra.read_msra_joints(tmp_path / 'joint.txt')
    assert joints.shape == (1, 21, 3) and joints.dtype == np.float32
    np.testing.assert_array_equal(joints[0, 0], [10, -20, 400])
    u, v, z = MSRA_INTRINSICS.project(joints[0, 0])
    assert v < MSRA_INTRINSICS.cy and z > 0  # above the centre = smaller row
    msra.write_msra_joints(tmp_path / 'again.txt', joints)
    assert (tmp_path / 'again.txt').read_text().split('\n')[1].split()[:3] == ['10.0', '20.0',
                                                                             '-400.0']


def test_msra_joint_count_mismatch_is_reported(tmp_path):
    (tmp_path / 'joint.txt').write_text('2\n' + ' '.join(['1'] * 63) + '\n')
    with pytest.raises(DatasetFormatError, match='says 2 frames, found 1'):
        msra.read_msra_joints(tmp_path / 'joint.txt')


def test_iter_msra_streams_and_filters(tmp_path):
    rng = np.random.default_rng(2)
    with msra.MsraWriter(tmp_path) as writer:
        for subject in ('0', '1'):
            for gesture in ('TIP', '5'):
                writer.write(_msra_frame(rng, subject, gesture, stretched=False))
    frames = msra.iter_msra(tmp_path, subjects=[1], gestures=['5'])
    assert isinstance(frames, types.GeneratorType)
    first = next(frames)
    assert (first.subject, first.gesture, first.name) == ('P1', '5', 'P1/5/000000_depth.bin')
    assert first.stretched is None
    assert next(frames, None) is None
    # gesture folders come in MSRA's order: '5' before 'TIP'
    assert [f.gesture for f in msra.iter_msra(tmp_path, subjects=['P0'])] == ['5', 'TIP']
    # one subject named twice ('0' and 'P0') is read once
    assert len(list(msra.iter_msra(tmp_path, subjects=['0', 'P0', 0]))) == 2


def test_msra_subject_names():
    assert msra.msra_subject('3') == msra.msra_subject('P3') == msra.msra_subject(3) == 'P3'
    with pytest.raises(DatasetFormatError, match='subject'):
        msra.msra_subject('left')


def test_msra_writer_refuses_frames_it_cannot_store(tmp_path):
    rng = np.random.default_rng(3)
    frame = _msra_frame(rng, gesture='')
    with msra.MsraWriter(tmp_path) as writer, pytest.raises(DatasetFormatError, match='gesture'):
        writer.write(frame)
    frame = _msra_frame(rng)
    frame.layout, frame.joints_mm = ICVL16, np.zeros((16, 3), np.float32)
    with msra.MsraWriter(tmp_path) as writer, pytest.raises(DatasetFormatError, match='MSRA21'):
        writer.write(frame)


def test_stretched_file_round_trip_and_errors(tmp_path):
    flags = np.array([[1, 0, 0, 0, 1], [0, 0, 0, 0, 0]], bool)
    msra.write_stretched(tmp_path / 's.txt', flags)
    assert (tmp_path / 's.txt').read_text() == '2\n1 0 0 0 1\n0 0 0 0 0\n'
    np.testing.assert_array_equal(msra.read_stretched(tmp_path / 's.txt'), flags)
    (tmp_path / 'bad.txt').write_text('1\n1 0 2 0 1\n')
    with pytest.raises(DatasetFormatError, match='five 0/1 flags'):
        msra.read_stretched(tmp_path / 'bad.txt')


def test_read_msra_labels_matches_iter(tmp_path):
    rng = np.random.default_rng(4)
    with msra.MsraWriter(tmp_path) as writer:
        for gesture in ('1', '2'):
            writer.write(_msra_frame(rng, '8', gesture))
    joints, flags = msra.read_msra_labels(tmp_path)
    frames = list(msra.iter_msra(tmp_path))
    np.testing.assert_array_equal(joints, np.stack([f.joints_mm for f in frames]))
    np.testing.assert_array_equal(flags, np.stack([f.stretched for f in frames]))


# ----------------------------------------------------------------------------- ICVL / NYU

def _image_frame(rng, layout, intrinsics, name):
    depth = np.zeros((intrinsics.height, intrinsics.width), np.uint16)
    depth[40:120, 60:160] = rng.integers(250, 600, (80, 100))
    uvd = np.column_stack([rng.uniform(60, 160, layout.num_joints),
                           rng.uniform(40, 120, layout.num_joints),
                           rng.uniform(250, 600, layout.num_joints)])
    joints = intrinsics.unproject(uvd).astype(np.float32)
    return LabelledFrame(depth_mm=depth, intrinsics=intrinsics, joints_mm=joints, layout=layout,
                         name=name)


@pytest.mark.parametrize('module, writer, reader, layout, intrinsics', [
    ('icvl', icvl.IcvlWriter, icvl.iter_icvl, ICVL16, icvl.ICVL_IMAGE_INTRINSICS),
    ('nyu', nyu.NyuWriter, nyu.iter_nyu, NYU14, NYU_INTRINSICS),
])
def test_image_dataset_round_trip(tmp_path, module, writer, reader, layout, intrinsics):
    rng = np.random.default_rng(5)
    frames = [_image_frame(rng, layout, intrinsics, f'seq_a/image_{i:04d}.png') for i in range(3)]
    with writer(tmp_path) as out:
        for frame in frames:
            out.write(frame)
    read = reader(tmp_path, 'labels.txt')
    assert not isinstance(read, list)
    read = list(read)
    assert len(read) == 3
    for original, back in zip(frames, read):
        assert back.depth_mm.dtype == np.uint16
        np.testing.assert_array_equal(back.depth_mm, original.depth_mm)
        np.testing.assert_allclose(back.joints_mm, original.joints_mm, atol=1e-3)
        assert back.layout is layout and back.name == original.name and back.subject == 'seq_a'
        assert back.intrinsics == intrinsics


def test_nyu_depth_is_green_high_byte_blue_low_byte(tmp_path):
    import cv2

    image = np.zeros((480, 640, 3), np.uint8)
    image[0, 0] = (0x34, 0x02, 0xFF)  # B, G, R: depth 2 * 256 + 0x34 = 564
    cv2.imwrite(str(tmp_path / 'd.png'), image)
    depth = nyu.read_nyu_depth(tmp_path / 'd.png')
    assert depth.dtype == np.uint16 and depth[0, 0] == 564 and depth[0, 1] == 0


def test_icvl_reader_rejects_8bit_png(tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / 'x.png'), np.zeros((240, 320), np.uint8))
    with pytest.raises(ImageDecodeError, match='16-bit'):
        icvl.read_icvl_depth(tmp_path / 'x.png')


def test_icvl_labels_without_names_need_a_list_file(tmp_path):
    rng = np.random.default_rng(6)
    frame = _image_frame(rng, ICVL16, icvl.ICVL_IMAGE_INTRINSICS, 'image_0000.png')
    icvl.write_icvl_depth(tmp_path / 'image_0000.png', frame.depth_mm)
    uvd = icvl.ICVL_IMAGE_INTRINSICS.project(frame.joints_mm)[None]
    results.write_uvd_labels(tmp_path / 'labels.txt', uvd)
    with pytest.raises(DatasetFormatError, match='list_file'):
        list(icvl.iter_icvl(tmp_path, 'labels.txt'))
    (tmp_path / 'list.txt').write_text('image_0000.png\n')
    (back,) = icvl.iter_icvl(tmp_path, 'labels.txt', list_file='list.txt')
    np.testing.assert_allclose(back.joints_mm, frame.joints_mm, atol=1e-3)


def _icvl_training_folder(tmp_path, rng, n=3):
    """The real archive's layout: Training/labels.txt, images under Training/Depth/."""
    frames = [_image_frame(rng, ICVL16, icvl.ICVL_IMAGE_INTRINSICS,
                           f'201403121135/image_{i:04d}.png') for i in range(n)]
    with icvl.IcvlWriter(tmp_path / 'Training' / 'Depth') as out:
        for frame in frames:
            out.write(frame)
    (tmp_path / 'Training' / 'Depth' / 'labels.txt').rename(tmp_path / 'Training' / 'labels.txt')
    return frames


@pytest.mark.parametrize('data', ['Training', 'Training/Depth'])
def test_icvl_archive_layout_from_either_folder(tmp_path, data):
    frames = _icvl_training_folder(tmp_path, np.random.default_rng(8))
    root = tmp_path / data
    read = list(icvl.iter_icvl(root, icvl.default_label_file(root)))
    assert [f.name for f in read] == [f.name for f in frames]
    np.testing.assert_array_equal(read[2].depth_mm, frames[2].depth_mm)
    assert list(icvl.iter_icvl(root))[0].name == frames[0].name   # labels.txt found by default


def test_icvl_listed_images_that_are_missing_are_skipped_and_logged(tmp_path, caplog):
    frames = _icvl_training_folder(tmp_path, np.random.default_rng(9), n=4)
    for k in (0, 2):                  # the first listed one too: the Depth folder is still found
        (tmp_path / 'Training' / 'Depth' / frames[k].name).unlink()
    with caplog.at_level('WARNING', logger='ihpe_ros.datasets.icvl'):
        read = list(icvl.iter_icvl(tmp_path / 'Training'))
    assert [f.name for f in read] == [frames[k].name for k in (1, 3)]
    assert any(frames[2].name in r.getMessage() for r in caplog.records)
    assert any('2 images listed' in r.getMessage() for r in caplog.records)
    # An image that is there but does not read still stops the run.
    (tmp_path / 'Training' / 'Depth' / frames[3].name).write_bytes(b'not a png')
    with pytest.raises(ImageDecodeError):
        list(icvl.iter_icvl(tmp_path / 'Training'))


def test_msra_labelled_frames_that_are_missing_are_skipped_and_logged(tmp_path, caplog):
    rng = np.random.default_rng(10)
    with msra.MsraWriter(tmp_path) as writer:
        for _ in range(3):
            writer.write(_msra_frame(rng, '0', '5', stretched=False))
    (tmp_path / 'P0' / '5' / '000001_depth.bin').unlink()
    with caplog.at_level('WARNING', logger='ihpe_ros.datasets.msra'):
        names = [f.name for f in msra.iter_msra(tmp_path)]
    assert names == ['P0/5/000000_depth.bin', 'P0/5/000002_depth.bin']
    assert any('000001_depth.bin' in r.getMessage() for r in caplog.records)


# ----------------------------------------------------------------------------- joint files

def test_uvd_labels_with_and_without_names(tmp_path):
    uvd = np.arange(2 * 16 * 3, dtype=np.float64).reshape(2, 16, 3) + 0.5
    results.write_uvd_labels(tmp_path / 'a.txt', uvd, names=['x/1.png', 'x/2.png'])
    results.write_uvd_labels(tmp_path / 'b.txt', uvd)
    names, a = results.read_uvd_labels_with_names(tmp_path / 'a.txt', 16)
    assert names == ['x/1.png', 'x/2.png']
    np.testing.assert_array_equal(a, uvd)
    np.testing.assert_array_equal(results.read_uvd_labels(tmp_path / 'b.txt', 16), uvd)
    with pytest.raises(DatasetFormatError, match='expected 42 numbers'):
        results.read_uvd_labels(tmp_path / 'b.txt', 14)


def test_result_file_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    joints = rng.uniform(-100, 500, (4, 21, 3)).astype(np.float32)
    joints[1, 3] = np.nan
    flags = rng.random((4, 5)) < 0.5
    path = tmp_path / 'r.csv'
    results.write_result_file(path, joints, MSRA21, names=['a', 'b', 'c', 'd'], stretched=flags)
    assert path.read_text().startswith(results.RESULT_MAGIC + '\n# layout: msra\n')
    back, layout, back_flags, names = results.read_result_file(path)
    assert layout is MSRA21 and names == ['a', 'b', 'c', 'd']
    np.testing.assert_array_equal(back.astype(np.float32), joints)
    np.testing.assert_array_equal(back_flags, flags)
    results.write_result_file(tmp_path / 'n.csv', joints[:, :14], NYU14)
    back, layout, back_flags, _ = results.read_result_file(tmp_path / 'n.csv')
    assert layout is NYU14 and back_flags is None and back.shape == (4, 14, 3)


def test_result_file_with_wrong_header_is_reported(tmp_path):
    path = tmp_path / 'r.csv'
    results.write_result_file(path, np.zeros((1, 16, 3)), ICVL16)
    path.write_text(path.read_text().replace('# layout: icvl', '# layout: msra'))
    with pytest.raises(DatasetFormatError, match='column header does not match'):
        results.read_result_file(path)


def test_load_joints_file_recognises_each_kind(tmp_path):
    rng = np.random.default_rng(8)
    frames = [_msra_frame(rng, '2', '1') for _ in range(2)]
    with msra.MsraWriter(tmp_path / 'msra') as writer:
        for frame in frames:
            writer.write(frame)
    expected = np.stack([f.joints_mm for f in frames])
    for source in (tmp_path / 'msra', tmp_path / 'msra' / 'P2' / '1' / 'joint.txt'):
        joints, layout, flags = results.load_joints_file(source, 'msra')
        assert layout is MSRA21
        np.testing.assert_array_equal(joints, expected)
        np.testing.assert_array_equal(flags, np.stack([f.stretched for f in frames]))
    uvd = rng.uniform(100, 300, (3, 16, 3))
    results.write_uvd_labels(tmp_path / 'icvl.txt', uvd)
    joints, layout, flags = results.load_joints_file(tmp_path / 'icvl.txt', 'icvl')
    assert layout is ICVL16 and flags is None
    np.testing.assert_allclose(joints, ICVL_INTRINSICS.unproject(uvd), atol=1e-4)
    with pytest.raises(DatasetFormatError, match='does not exist'):
        results.load_joints_file(tmp_path / 'nope.txt', 'icvl')


@pytest.mark.skipif(not PUBLISHED.is_dir(), reason=f'{PUBLISHED} (shared real data) is absent')
def test_published_icvl_label_file_with_and_without_names_agree():
    gt_dir = PUBLISHED / 'groundtruth' / 'icvl'
    plain = results.read_uvd_labels(gt_dir / 'icvl_test_groundtruth_label.txt', 16)
    names, seq1 = results.read_uvd_labels_with_names(gt_dir / 'test_seq_1.txt', 16)
    assert plain.shape == (1596, 16, 3) and seq1.shape == (702, 16, 3)
    assert names[0] == 'test_seq_1/image_0000.png'
    np.testing.assert_allclose(plain[:702], seq1, atol=1e-3)


def test_icvl_with_no_listed_image_found_is_a_clear_error(tmp_path):
    _icvl_training_folder(tmp_path, np.random.default_rng(11))
    (tmp_path / 'Training' / 'Depth').rename(tmp_path / 'Training' / 'Elsewhere')
    with pytest.raises(DatasetFormatError, match='none of the 3 images listed'):
        list(icvl.iter_icvl(tmp_path / 'Training'))


def test_icvl_default_label_file_ignores_the_working_directory(tmp_path, monkeypatch):
    frames = _icvl_training_folder(tmp_path, np.random.default_rng(12))
    elsewhere = tmp_path / 'cwd'
    elsewhere.mkdir()
    (elsewhere / 'labels.txt').write_text('not a label file at all\n')
    monkeypatch.chdir(elsewhere)
    assert [f.name for f in icvl.iter_icvl(tmp_path / 'Training')] == [f.name for f in frames]


def test_msra_with_no_labelled_frame_found_is_a_clear_error(tmp_path):
    rng = np.random.default_rng(13)
    with msra.MsraWriter(tmp_path) as writer:
        writer.write(_msra_frame(rng, '0', '5', stretched=False))
    (tmp_path / 'P0' / '5' / '000000_depth.bin').unlink()
    with pytest.raises(DatasetFormatError, match='none of the 1 frames'):
        list(msra.iter_msra(tmp_path))


def test_msra_bin_writer_refuses_what_the_reader_would_refuse(tmp_path):
    from ihpe_ros.datasets.msra import MAX_SIDE, read_msra_bin, write_msra_bin

    depth = np.zeros((4, MAX_SIDE), np.float32)
    depth[1, 2] = 500.0
    write_msra_bin(tmp_path / 'ok.bin', depth)
    assert read_msra_bin(tmp_path / 'ok.bin')[0].shape == (4, MAX_SIDE)
    with pytest.raises(ValueError, match='sides from 1 to 4096'):
        write_msra_bin(tmp_path / 'wide.bin', np.zeros((4, MAX_SIDE + 1), np.float32))
    assert not (tmp_path / 'wide.bin').exists()



# -- damaged text inputs: a DatasetFormatError naming the file, never a traceback or a shifted read

def _joint_file(tmp_path, value=None, line=1):
    from ihpe_ros.datasets.msra import write_msra_joints

    path = tmp_path / 'joint.txt'
    write_msra_joints(path, np.full((2, 21, 3), 100.0, np.float32))
    if value is not None:
        lines = path.read_text().splitlines()
        tokens = lines[line].split()
        tokens[4] = value
        lines[line] = ' '.join(tokens)
        path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.mark.parametrize('value', ['nan', 'inf', '-inf', '1e39'])
def test_msra_joints_that_are_not_finite_name_their_line(tmp_path, value):
    from ihpe_ros.datasets.msra import read_msra_joints

    assert read_msra_joints(_joint_file(tmp_path)).shape == (2, 21, 3)
    with pytest.raises(DatasetFormatError, match=r'joint\.txt:3: a coordinate is not a finite'):
        read_msra_joints(_joint_file(tmp_path, value, line=2))


@pytest.mark.parametrize('reader', ['msra_joints', 'stretched', 'uvd', 'result'])
def test_binary_junk_in_a_text_input_is_a_format_error(tmp_path, reader):
    from ihpe_ros.datasets.msra import read_msra_joints, read_stretched

    path = tmp_path / 'junk.txt'
    path.write_bytes(b'1\n' + bytes(range(128, 256)) * 8)
    read = {'msra_joints': read_msra_joints, 'stretched': read_stretched,
            'uvd': lambda p: results.read_uvd_labels(p, 16),
            'result': results.read_result_file}[reader]
    with pytest.raises(DatasetFormatError, match='junk.txt'):
        read(path)


def test_a_stretched_count_in_other_digits_is_a_format_error(tmp_path):
    from ihpe_ros.datasets.msra import read_stretched

    path = tmp_path / 'stretched.txt'
    path.write_text('\u00b2\n1 1 1 1 1\n1 0 0 0 0\n', encoding='utf-8')
    with pytest.raises(DatasetFormatError, match='frame count'):
        read_stretched(path)


def test_uvd_lines_with_one_number_too_many_or_not_finite_are_refused(tmp_path):
    uvd = np.tile(np.array([[100.0, 80.0, 500.0]]), (16, 1))[None].repeat(2, axis=0)
    good = tmp_path / 'good.txt'
    results.write_uvd_labels(good, uvd)
    assert results.read_uvd_labels(good, 16).shape == (2, 16, 3)
    named = tmp_path / 'named.txt'
    results.write_uvd_labels(named, uvd, names=['a/image_0.png', 'a/image_1.png'])
    assert results.read_uvd_labels_with_names(named, 16)[0] == ['a/image_0.png', 'a/image_1.png']
    extra = tmp_path / 'extra.txt'           # a name-less file with one column too many
    extra.write_text(''.join(line + ' 1.0\n' for line in good.read_text().splitlines()))
    with pytest.raises(DatasetFormatError, match=r'extra\.txt:1: 49 numbers, expected 48'):
        results.read_uvd_labels(extra, 16)
    underscored = tmp_path / 'underscored.txt'
    underscored.write_text(good.read_text().replace('500.000000', '5_00', 1))
    with pytest.raises(DatasetFormatError, match=r'underscored\.txt:1: not a number'):
        results.read_uvd_labels(underscored, 16)
    with_nan = tmp_path / 'nan.txt'
    with_nan.write_text(good.read_text().replace('500.000000', 'nan', 1))
    with pytest.raises(DatasetFormatError, match=r'nan\.txt:1: a coordinate is not a finite'):
        results.read_uvd_labels(with_nan, 16)


def test_result_file_flags_other_than_0_and_1_are_refused(tmp_path):
    from ihpe_ros.joints import MSRA21

    path = tmp_path / 'r.csv'
    results.write_result_file(path, np.zeros((1, 21, 3)), MSRA21, stretched=np.ones((1, 5), bool))
    assert results.read_result_file(path)[2].all()
    path.write_text(path.read_text().rstrip('\n')[:-1] + '7\n')
    with pytest.raises(DatasetFormatError, match='0 or 1'):
        results.read_result_file(path)


def test_a_missing_default_icvl_label_file_is_named_once(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'data').mkdir()
    with pytest.raises(DatasetFormatError) as caught:
        list(icvl.iter_icvl('data', icvl.default_label_file('data')))
    assert 'data/labels.txt' in str(caught.value) and 'data/data' not in str(caught.value)


@pytest.mark.parametrize('text', ['a-b', '8-99999999999', '5-3', '1-'])
def test_subject_ranges_that_are_not_ranges_are_refused(text):
    from ihpe_ros.commands.train import parse_subjects
    from ihpe_ros.errors import IhpeError

    assert parse_subjects('0-2,1,8,8') == ['0', '1', '2', '8']       # each subject once
    with pytest.raises(IhpeError, match='--subjects'):
        parse_subjects(text)


@pytest.mark.parametrize('argv, message', [
    (['train', 'baseline', '--out', 'x', '--trees', '0'], 'expected an integer >= 1'),
    (['train', 'voting', '--out', 'x', '--pixels-per-image', '-3'], 'expected an integer >= 1'),
    (['train', 'baseline', '--out', 'x', '--random-poses', '2'], 'from 0 to 1'),
    (['synth', '--out', 'x', '--width', '5000'], '1 to 4096 pixels'),
    (['synth', '--out', 'x', '--random-poses', 'nan'], 'from 0 to 1'),
    # These used to train on nothing (0 frames per gesture), or to fail with a traceback deep
    # in scikit-learn or joblib after the frames were rendered.
    (['train', 'baseline', '--out', 'x', '--frames-per-gesture', '0'], 'expected an integer >= 1'),
    (['train', 'baseline', '--out', 'x', '--test-frames-per-gesture', '0'],
     'expected an integer >= 1'),
    (['train', 'baseline', '--out', 'x', '--jobs', '0'], 'expected an integer >= 1'),
    (['train', 'baseline', '--out', 'x', '--update-folds', '-1'], 'expected an integer >= 0'),
    (['train', 'voting', '--out', 'x', '--stride', '0'], 'expected an integer >= 1'),
    (['train', 'names', '--out', 'x', '--c', 'nan'], 'expected a finite number > 0'),
    (['train', 'shipped', '--out', 'x', '--jobs', '-2'], 'expected an integer >= 1'),
    (['evaluate', '--synthetic', '--json', 'x', '--frames-per-gesture', '0'],
     'expected an integer >= 1'),
    (['bench', '--json', 'x', '--replay-seconds', '-1'], 'expected a finite number >= 0'),
])
def test_cli_option_values_out_of_range_are_usage_errors(argv, message, capsys, tmp_path):
    from ihpe_ros.cli import main

    argv = [str(tmp_path / 'x') if a == 'x' else a for a in argv]
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()                   # refused before any work


@pytest.mark.parametrize('camera, message', [
    (['--fx', '1e-30'], 'a hand 900 mm away would be a speck'),
    (['--fy', '20'], 'a hand 900 mm away would be a speck'),
    (['--cx', '1e9'], 'outside the 320x240 image'),
    (['--cy', '-3'], 'outside the 320x240 image'),
    (['--width', '64', '--height', '48', '--fx', '241'], 'would not fit in the image'),
])
@pytest.mark.parametrize('output', [['--format', 'msra'], ['--format', 'bag']])
def test_synth_refuses_a_camera_that_would_not_show_the_hand(camera, message, output, capsys,
                                                             tmp_path):
    # Such a camera used to write a dataset (or bags) of empty or sub-pixel hands.
    from ihpe_ros.cli import main

    out = tmp_path / 'out'
    code = main(['synth', *output, '--out', str(out), '--frames-per-gesture', '1', *camera])
    err = capsys.readouterr().err
    assert code != 0 and message in err and 'Traceback' not in err
    assert not out.exists() or not any(out.rglob('*.*'))


def test_synth_renders_through_a_camera_given_in_part(tmp_path):
    # Only --width given: the focal length scales with it and the principal point centres.
    import argparse

    from ihpe_ros.commands import synth as synth_command

    parser = argparse.ArgumentParser()
    synth_command.add_arguments(parser)
    camera = synth_command._intrinsics(parser.parse_args(['--width', '160', '--height', '120']),
                                       MSRA_INTRINSICS)
    assert (camera.width, camera.height, camera.cx, camera.cy) == (160, 120, 79.5, 59.5)
    assert camera.fx == pytest.approx(241.42 / 2, rel=0.01)


def test_an_output_path_that_cannot_be_written_is_one_error_line(tmp_path, capsys):
    from ihpe_ros.cli import main

    gt = tmp_path / 'gt.txt'
    results.write_uvd_labels(gt, np.tile(np.array([[100.0, 80.0, 500.0]]), (16, 1))[None],
                             names=['a.png'])
    (tmp_path / 'adir').mkdir()
    code = main(['evaluate', '--format', 'icvl', '--gt', str(gt), '--pred', str(gt), '--json',
                 str(tmp_path / 'adir')])
    err = capsys.readouterr().err
    assert code == 1 and 'ihpe-ros evaluate: error:' in err and 'adir' in err
    assert 'Traceback' not in err


def test_msra_frames_carry_their_hand_mask_so_voting_trains_on_them(tmp_path):
    # MSRA15 stores the segmented hand: its valid pixels are the mask. Without one, the
    # README's `train voting --format msra` found 0 training samples.
    from ihpe_ros.cli import main
    from ihpe_ros.synth import generate_frames

    with msra.MsraWriter(tmp_path / 'msra') as writer:
        for frame in generate_frames(['0', '1'], 1, 0, gestures=['1', '5']):
            writer.write(frame)
    frames = list(msra.iter_msra(tmp_path / 'msra'))
    assert all(f.mask is not None and f.mask.any() for f in frames)
    np.testing.assert_array_equal(frames[0].mask, frames[0].depth_mm > 0)
    assert main(['train', 'voting', '--format', 'msra', '--data', str(tmp_path / 'msra'),
                 '--subjects', '0-1', '--trees', '1', '--max-depth', '4', '--candidates', '20',
                 '--max-features', '10', '--out', str(tmp_path / 'model')]) == 0


@pytest.mark.parametrize('writer', ['msra', 'icvl', 'nyu'])
def test_dataset_writers_refuse_a_frame_of_another_camera(tmp_path, writer):
    # Their layouts keep no camera: read back through the dataset's, a frame projected with
    # fx 300 would come back with joints 24 % off the true ones.
    from dataclasses import replace

    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.commands.synth import to_icvl_frame
    from ihpe_ros.synth import generate_frames

    frame = next(generate_frames(['0'], 1, 0, gestures=['5']))
    other = replace(frame, intrinsics=Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240))
    if writer == 'msra':
        out = msra.MsraWriter(tmp_path)
    elif writer == 'icvl':
        out, other = icvl.IcvlWriter(tmp_path), to_icvl_frame(other)
    else:
        pytest.importorskip('cv2')
        out = nyu.NyuWriter(tmp_path)
        other = replace(other, layout=NYU14, joints_mm=np.zeros((14, 3), np.float32) + 400)
    with out, pytest.raises(DatasetFormatError, match='keeps no camera'):
        out.write(other)


def test_synth_dataset_formats_refuse_another_camera_before_rendering(tmp_path, capsys):
    from ihpe_ros.cli import main

    code = main(['synth', '--format', 'icvl', '--out', str(tmp_path / 'o'), '--fx', '300',
                 '--frames-per-gesture', '1'])
    assert code != 0 and 'read back through the dataset camera' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()
