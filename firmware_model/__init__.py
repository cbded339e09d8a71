"""The tracked object's LPC1313 board: timer capture, interrupts, firmware, UART and USB bridge."""
from .board import Board
from .config import BoardConfig

__all__ = ["Board", "BoardConfig"]
