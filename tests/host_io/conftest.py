"""Shared pieces of the host I/O tests: the truth pose, its constellation, scripted boards on ptys."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fakeboard import ScriptedBoard, rotation_x, rotation_z  # noqa: E402

import protocol  # noqa: E402

# An off-axis pose (azimuth about 70°, below the base station), turned and tilted: the general case.
# Rx(1.2) turns the sensors' +z normals towards -y, so they face the base station as they must.
TRUE_ROTATION = rotation_z(0.3) @ rotation_x(1.2)
TRUE_POSITION = np.array([0.55, 1.6, -0.35])


@pytest.fixture
def quad() -> protocol.Constellation:
    return protocol.Constellation.load("quad")


@pytest.fixture
def truth_points(quad) -> np.ndarray:
    """The quad's sensors in the base frame at the true pose."""
    return quad.positions @ TRUE_ROTATION.T + TRUE_POSITION


@pytest.fixture
def make_board(tmp_path):
    """make_board(points, link_name='board', **options) -> (board, symlink path), cleaned up after the test."""
    boards = []

    def make(points, link_name="board", **options):
        board = ScriptedBoard(points, **options)
        target = board.open_pty()
        link = tmp_path / link_name
        tmp = tmp_path / (link_name + ".new")
        os.symlink(target, tmp)
        os.replace(tmp, link)  # atomic re-point, as udev does for /dev/serial/by-id
        boards.append(board)
        return board, str(link)

    yield make
    for board in boards:
        if board.fd is not None:
            board.stop()
