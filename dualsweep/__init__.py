"""dualsweep: emulator, firmware model and host stack for rotary-laser tracking; this package joins them."""
