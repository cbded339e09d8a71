"""The board's chip and firmware in C (cffi): engine.c runs chip.py's event model around firmware/core,
byte-identical to the Python Chip + Firmware; board_engine.py is its Python face for Board."""
