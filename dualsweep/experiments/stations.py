"""Several base stations, measured end to end on `dualsweep run`'s own loop.

- coverage: the share of a 5 x 5 x 2 m room box of up-facing sensors that >= 1, >= 2, ... stations
  see (emulator.coverage, from the rig alone);
- accuracy: position and orientation RMSE, pose rate and the 3-sensor object's decided share with the
  first 1, 2 and 4 stations of the `four-stations` room, on the same trajectory and seed, over the
  poses solved with every station's calibration (each broadcast takes 7.5 s x the station count);
- sharing: what the two ways of sharing the room cost per station: Sweeps received, the share of
  their sensor slots that saw a pulse and that saw several (a foreign pulse in the window: MULTIPLE),
  and the pose error (median and share within 10 cm: a free-running room's poses are mostly wrong, so
  an RMSE would only measure how far the worst went), locked in time division or running free.
"""
from __future__ import annotations

# The rig loader, the run loop and the emulator are imported inside the functions, as in budget.py: the
# experiments package is loaded by the CLI, and `dualsweep --help` need not load the whole chain.

import tomllib

import numpy as np

from protocol import Decoder, PulseFlags, Sweep

STATION_COUNTS = (1, 2, 4)
CONSTELLATIONS = ("quad", "paper-triangle")
SHARINGS = ("time-division", "free-running")
# Free-running stations: each motor's own speed (a 0.3 % spread, as stock motor controllers hold) and
# its own start; time division runs them all at 15 Hz from station 0's first sync.
FREE_RATES_HZ = (15.0, 15.04, 14.96, 15.08)
FREE_START_S = (0.001, 0.014, 0.027, 0.040)
# A 3-sensor pose is on the right P3P branch when its orientation is this close to the truth: the
# other branches of the plates and ranges here are tens of degrees away (docs/host.md).
BRANCH_RAD = 0.17
MULTIPLE, SEEN = int(PulseFlags.MULTIPLE), int(PulseFlags.SEEN)


def rig_table(preset: str, stations: int, *, sharing: str = "time-division", constellation: str | None = None,
              seed: int = 1) -> dict:
    """The preset's rig table with its first ``stations`` base stations (and the host's survey of them)."""
    from dualsweep.rig import preset_text

    table = tomllib.loads(preset_text(preset, seed))
    table["base_stations"] = table["base_stations"][:stations]
    table["host"]["stations"] = table["host"]["stations"][:stations]
    table["room"] = {"sharing": sharing}
    if sharing == "free-running":
        for k, station in enumerate(table["base_stations"]):
            station["rotor_rate_hz"] = FREE_RATES_HZ[k]
            station["first_sync_s"] = FREE_START_S[k]
    if constellation is not None:
        for obj in table["objects"]:
            obj["constellation"] = constellation
    return table


def coverage_rows(presets=("two-stations", "four-stations")) -> list[dict]:
    """Per preset: the share of the room box seen by >= k stations, k = 1..N."""
    from dualsweep.rig import load_rig
    from emulator.coverage import shares

    return [{"preset": p, "shares": shares(load_rig(preset=p).world)} for p in presets]


def _run(table: dict, duration_s: float, seed: int):
    """Run a rig table; returns (summary, records, per-station sweep figures)."""
    from dualsweep.rig import rig_from_table
    from dualsweep.run import RigRun, RunOptions

    runner = RigRun(rig_from_table(table, "experiment stations", seed=seed),
                    RunOptions(duration_s=duration_s, keep_records=True))
    decoders: dict[int, Decoder] = {}
    slots: dict[int, list[int]] = {}   # station -> [sweeps, sensor slots, seen, multiple]

    def count(index: int, _arrival_ps: int, data: bytes) -> None:
        for msg in decoders.setdefault(index, Decoder()).feed(data):
            if isinstance(msg, Sweep):
                s = slots.setdefault(msg.base_station, [0, 0, 0, 0])
                s[0] += 1
                s[1] += len(msg.pulses)
                s[2] += sum(1 for p in msg.pulses if p.flags & SEEN)
                s[3] += sum(1 for p in msg.pulses if p.flags & MULTIPLE)

    runner.byte_listeners.append(count)
    try:
        summary = runner.run()
    finally:
        runner.close()
    return summary, runner.evaluator.records, slots


def _rmse(values) -> float:
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values ** 2))) if len(values) else float("nan")


def accuracy_rows(duration_s: float = 60.0, seed: int = 1) -> list[dict]:
    """Per constellation and station count (the four-stations room): RMSE, pose rate, decided share."""
    rows = []
    for constellation in CONSTELLATIONS:
        for n in STATION_COUNTS:
            summary, records, _ = _run(rig_table("four-stations", n, constellation=constellation, seed=seed),
                                       duration_s, seed)
            records = [r for r in records if r.calibrated]
            multi = [r for r in records if len(r.stations) >= 2]
            right = [r for r in multi if not r.ambiguous and r.orientation_error_rad < BRANCH_RAD]
            rows.append({"constellation": constellation, "stations": n, "poses": len(records),
                         "pose_rate_hz": summary.pose_rate_hz,
                         "position_rmse_m": _rmse([r.position_error_m for r in records]),
                         "orientation_rmse_rad": _rmse([r.orientation_error_rad for r in records]),
                         "ambiguous_fraction": float(np.mean([r.ambiguous for r in records])) if records else float("nan"),
                         "multi_station_poses": len(multi),
                         "decided_fraction": len(right) / len(multi) if multi else float("nan")})
    return rows


def sharing_rows(duration_s: float = 60.0, seed: int = 1) -> list[dict]:
    """Per station count (2, 4) and sharing mode: per-station Sweep slots seen / MULTIPLE, pose error."""
    rows = []
    for n in (2, 4):
        for sharing in SHARINGS:
            summary, records, slots = _run(rig_table("four-stations", n, sharing=sharing, seed=seed), duration_s, seed)
            per = {k: {"sweeps": v[0], "seen_fraction": v[2] / v[1] if v[1] else float("nan"),
                       "multiple_fraction": v[3] / v[1] if v[1] else float("nan")} for k, v in sorted(slots.items())}
            error = np.array([r.position_error_m for r in records])
            rows.append({"stations": n, "sharing": sharing, "per_station": per, "poses": len(records),
                         "pose_rate_hz": summary.pose_rate_hz,
                         "position_median_m": float(np.median(error)) if len(error) else float("nan"),
                         "within_10cm_fraction": float(np.mean(error < 0.1)) if len(error) else float("nan")})
    return rows


def markdown(coverage: list[dict], accuracy: list[dict], sharing: list[dict], command: str) -> str:
    """The three tables (millimetres, degrees and per cent for display)."""
    out = [f"Produced by `{command}`.", "", "Coverage of the 5 x 5 x 2 m room box (up-facing sensors, 10 cm grid):", "",
           "| preset | >= 1 | >= 2 | >= 3 | >= 4 |", "|---|---|---|---|---|"]
    for r in coverage:
        cells = [f"{v * 100:.1f} %" for v in r["shares"]] + [""] * (4 - len(r["shares"]))
        out.append(f"| {r['preset']} | " + " | ".join(cells) + " |")
    out += ["", "Accuracy on the same trajectory and seed, the first N stations of `four-stations`, time division:", "",
            "| constellation | stations | poses | rate (Hz) | position RMSE (mm) | orientation RMSE (deg) | ambiguous | "
            "decided (poses with >= 2 stations) |", "|---|---|---|---|---|---|---|---|"]
    for r in accuracy:
        decided = ("—" if r["multi_station_poses"] == 0 else
                   f"{r['decided_fraction'] * 100:.2f} % of {r['multi_station_poses']}")
        out.append(f"| {r['constellation']} | {r['stations']} | {r['poses']} | {r['pose_rate_hz']:.1f} | "
                   f"{r['position_rmse_m'] * 1e3:.2f} | {np.degrees(r['orientation_rmse_rad']):.3f} | "
                   f"{r['ambiguous_fraction'] * 100:.2f} % | {decided} |")
    out += ["", "Sharing the room: per station, its Sweeps and the share of their sensor slots with a pulse and with "
            "several (MULTIPLE: another station's pulse in the window):", "",
            "| stations | sharing | station: sweeps, seen, multiple | pose rate (Hz) | median position error (mm) | "
            "poses within 10 cm |", "|---|---|---|---|---|---|"]
    for r in sharing:
        per = "; ".join(f"{k}: {v['sweeps']}, {v['seen_fraction'] * 100:.1f} %, {v['multiple_fraction'] * 100:.1f} %"
                        for k, v in r["per_station"].items())
        out.append(f"| {r['stations']} | {r['sharing']} | {per} | {r['pose_rate_hz']:.1f} | "
                   f"{r['position_median_m'] * 1e3:.2f} | {r['within_10cm_fraction'] * 100:.1f} % |")
    return "\n".join(out) + "\n"
