# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros track``: one depth image file in, the joints out (JSON and overlay), and clear
errors for the usual mistakes."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from ihpe_ros.cli import main
from ihpe_ros.datasets.msra import write_msra_bin
from ihpe_ros.joints import FINGERTIPS
from ihpe_ros.tracker import HandTracker


@pytest.fixture(scope='module')
def hand_png(tmp_path_factory, test_frames):
    """A held-out frame with stretched fingers as a 16-bit PNG in 1/8 mm (as the SR305 stores
    depth), with the frame."""
    frame = next(f for f in test_frames if f.stretched is not None and f.stretched.sum() >= 2)
    path = tmp_path_factory.mktemp('track') / 'hand.png'
    cv2.imwrite(str(path), np.clip(np.rint(frame.depth_mm * 8.0), 0, 65535).astype(np.uint16))
    return path, frame


def test_track_writes_the_documented_json_and_an_overlay(hand_png, tmp_path, capsys):
    path, frame = hand_png
    k = frame.intrinsics
    out, overlay = tmp_path / 'out.json', tmp_path / 'overlay.png'
    code = main(['track', str(path), '--depth-scale', '0.125', '--fx', str(k.fx), '--fy',
                 str(k.fy), '--cx', str(k.cx), '--cy', str(k.cy), '--json', str(out),
                 '--overlay', str(overlay)])
    assert code == 0 and 'hand found' in capsys.readouterr().out
    report = json.loads(out.read_text())
    assert report['hand'] is True
    joints = np.array(report['joints_mm'])
    assert joints.shape == (21, 3) and len(report['stretched']) == 5
    assert len(report['refined']) == 21
    # The same as the tracker on the depth in mm (the PNG holds it to 1/8 mm).
    expected = HandTracker().track_mm((np.rint(frame.depth_mm * 8.0) / 8.0).astype(np.float32),
                                      k)
    np.testing.assert_allclose(joints, expected.joints_mm, atol=2e-3)
    assert report['stretched'] == [bool(s) for s in expected.stretched]
    assert np.median(np.linalg.norm(joints[FINGERTIPS] - frame.joints_mm[FINGERTIPS],
                                    axis=1)) < 60.0
    picture = cv2.imread(str(overlay))
    assert picture is not None and picture.shape[:2] == frame.depth_mm.shape


def test_track_without_a_hand_says_which_depths_it_saw(hand_png, tmp_path, capsys):
    path, frame = hand_png
    k = frame.intrinsics
    # Without --depth-scale the 1/8 mm units read as mm: the hand is 8 times too far.
    code = main(['track', str(path), '--fx', str(k.fx), '--fy', str(k.fy), '--cx', str(k.cx),
                 '--cy', str(k.cy), '--json', str(tmp_path / 'o.json')])
    printed = capsys.readouterr().out
    assert code == 0 and printed.startswith('no hand')
    assert 'is the scale right?' in printed
    assert json.loads((tmp_path / 'o.json').read_text())['hand'] is False


def test_track_without_a_hand_in_range_asks_no_scale_question(tmp_path, capsys):
    # A wall at 500 mm: in the searched range, no hand; the scale is not the problem.
    png = tmp_path / 'wall.png'
    cv2.imwrite(str(png), np.full((240, 320), 500, np.uint16))
    assert main(['track', str(png)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith('no hand') and '500 to 500 mm' in printed
    assert 'is the scale right?' not in printed


def test_track_msra_bin_uses_the_msra_camera(tmp_path, test_frames, capsys):
    frame = test_frames[0]
    path = tmp_path / '000000_depth.bin'
    write_msra_bin(path, frame.depth_mm)
    assert main(['track', str(path), '--json', str(tmp_path / 'o.json')]) == 0
    report = json.loads((tmp_path / 'o.json').read_text())
    expected = HandTracker().track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
    assert report['hand'] == expected.hand
    if expected.hand:
        np.testing.assert_allclose(report['joints_mm'], expected.joints_mm, atol=2e-3)


@pytest.mark.parametrize('mistake, message', [
    ('missing', 'does not exist'),
    ('png_as_bin', 'is a PNG, not an MSRA15 .bin file'),
    ('eight_bit', 'single-channel 16-bit PNG'),
    ('no_camera', 'give --fx --fy --cx --cy'),
    ('far_principal_point', 'principal point'),
    ('scale_of_a_bin', '--depth-scale applies to png16 images only'),
    ('infinite_scale', '--depth-scale must be a positive number'),
    ('json_in_no_folder', 'does not exist'),
    ('overlay_of_no_image_kind', 'give a .png file'),
    ('overlay_in_no_folder', 'does not exist'),
    ('overlay_over_the_input', 'would overwrite the input image'),
    ('json_over_the_overlay', 'would overwrite the --json output'),
    ('empty_json', 'an empty path'),
])
def test_track_mistakes_give_a_clear_error(tmp_path, capsys, mistake, message):
    png = tmp_path / 'd.png'
    cv2.imwrite(str(png), np.full((480, 640), 500, np.uint16))
    args = {'missing': [str(tmp_path / 'nope.png')],
            'png_as_bin': [str(png), '--format', 'msra-bin'],
            'eight_bit': [str(tmp_path / 'e.png')],
            'no_camera': [str(png)],
            'far_principal_point': [str(png), '--fx', '385', '--fy', '385', '--cx', '1e39',
                                    '--cy', '240'],
            'scale_of_a_bin': [str(tmp_path / 'd.bin'), '--depth-scale', '10'],
            'infinite_scale': [str(png), '--depth-scale', 'inf'],
            'json_in_no_folder': [str(png), '--json', str(tmp_path / 'no' / 'o.json')],
            'overlay_of_no_image_kind': [str(png), '--overlay', str(tmp_path / 'o.txt')],
            'overlay_in_no_folder': [str(png), '--overlay', str(tmp_path / 'no' / 'o.png')],
            'overlay_over_the_input': [str(png), '--fx', '385', '--fy', '385', '--cx', '320',
                                       '--cy', '240', '--overlay', str(png)],
            'json_over_the_overlay': [str(png), '--fx', '385', '--fy', '385', '--cx', '320',
                                      '--cy', '240', '--json', str(tmp_path / 'o.png'),
                                      '--overlay', str(tmp_path / 'o.png')],
            'empty_json': [str(png), '--json', ''],
            }[mistake]
    write_msra_bin(tmp_path / 'd.bin', np.full((240, 320), 500, np.float32))
    cv2.imwrite(str(tmp_path / 'e.png'), np.zeros((240, 320), np.uint8))
    before = png.read_bytes()
    code = main(['track', *args])
    assert code != 0
    assert message in capsys.readouterr().err
    assert not list(tmp_path.glob('o.*'))
    assert png.read_bytes() == before


def test_a_binned_nyu_image_gets_nyus_camera_not_msras():
    from types import SimpleNamespace

    from ihpe_ros.camera import MSRA_INTRINSICS, NYU_INTRINSICS
    from ihpe_ros.commands.track import intrinsics_for

    none = SimpleNamespace(fx=None, fy=None, cx=None, cy=None)
    half = intrinsics_for(none, 'nyu', 320, 240)
    assert half.fx == pytest.approx(NYU_INTRINSICS.fx / 2) and half.width == 320
    assert intrinsics_for(none, 'nyu', 640, 480) == NYU_INTRINSICS
    assert intrinsics_for(none, 'png16', 320, 240) == MSRA_INTRINSICS
