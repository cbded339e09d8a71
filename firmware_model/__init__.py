"""The tracked object's LPC1313 board: timer capture, interrupts, firmware, UART and USB bridge."""
