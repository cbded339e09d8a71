"""Value Change Dump (IEEE 1364-2005 section 18, four-state subset): one wire per sensor, timescale 1 ps."""
from __future__ import annotations

from typing import Iterable, TextIO

from .edges import Edge


def _identifier(index: int) -> str:
    """Short VCD identifier code: printable ASCII 33..126, base 94."""
    code = ""
    index += 1
    while index:
        index, digit = divmod(index - 1, 94)
        code = chr(33 + digit) + code
    return code


class VcdWriter:
    """Streams edges into a VCD file; signals `object<i>.sensor<j>` start low at time 0."""

    def __init__(self, out: TextIO, sensors_per_object: list[int], comment: str = ""):
        self.out = out
        self.ids = {}
        self.time = None
        lines = ["$date dualsweep emulated run $end", "$version dualsweep emulator $end"]
        if comment:
            lines.append(f"$comment {comment} $end")
        lines += ["$timescale 1 ps $end", "$scope module world $end"]
        n = 0
        for obj, count in enumerate(sensors_per_object):
            lines.append(f"$scope module object{obj} $end")
            for s in range(count):
                self.ids[(obj, s)] = _identifier(n)
                lines.append(f"$var wire 1 {self.ids[(obj, s)]} sensor{s} $end")
                n += 1
            lines.append("$upscope $end")
        lines += ["$upscope $end", "$enddefinitions $end", "#0", "$dumpvars"]
        lines += [f"0{code}" for code in self.ids.values()]
        lines.append("$end")
        out.write("\n".join(lines) + "\n")
        self.time = 0

    def write(self, edges: Iterable[Edge]) -> None:
        """Append edges (time-ordered, later than anything written before)."""
        parts = []
        for e in edges:
            if e.time_ps != self.time:
                parts.append(f"#{e.time_ps}\n")
                self.time = e.time_ps
            parts.append(f"{1 if e.rising else 0}{self.ids[(e.object_id, e.sensor)]}\n")
        self.out.write("".join(parts))

    def close(self, end_ps: int) -> None:
        """Mark the end of the dump so viewers show the whole duration."""
        if end_ps > self.time:
            self.out.write(f"#{end_ps}\n")
        self.out.flush()
