"""`dualsweep emulate`: the emulated rig as a virtual board on a pseudo-terminal or a serial port.

World and boards run paced to the wall clock; each tracked object is its own board and gets its own
pseudo-terminal (LINK for one object, LINK0, LINK1, ... for several). With --port the bytes go to a
real serial port or pyserial URL instead, which carries object 0 only.
"""
from __future__ import annotations

import select
import time

from firmware_model.arm import FirmwareFault, ImageError, UnicornMissing
from host.serial_port import PORT_ERRORS
from protocol.config_reader import ConfigError

from ..chain import Chain, steps
from ..pacer import RealTimePacer
from ..ports import BoardSerialPort, LinkError, PtyPort
from ..rig import RigError, load_rig, with_board, with_object_count
from . import cli_errors
from .cli_errors import CommandError
from .console import StopFlag

STEP_PS = 2 * 10**9   # the emulation catches up with the wall clock in 2 ms steps


def register(subparsers) -> None:
    """Add `dualsweep emulate`."""
    p = subparsers.add_parser(
        "emulate", help="run the emulated rig as a virtual board on a pseudo-terminal or serial port",
        description="Run world and firmware paced to the wall clock and expose each tracked object's board as "
                    "a pseudo-terminal (or object 0's on --port). Any serial program can open it; commands "
                    "written to it reach the firmware; the board survives the host closing and reopening it.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--config", metavar="FILE", help="rig TOML file")
    src.add_argument("--preset", metavar="NAME", help="shipped preset (default: paper)")
    p.add_argument("--seed", type=cli_errors.seed, help="override the rig's seed")
    p.add_argument("--objects", type=cli_errors.integer(1, 1000), default=None, metavar="K",
                   help="emulate K objects (copies of the rig's objects, spread apart), a pty each")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--pty", metavar="LINK", help="also make this symlink to the pseudo-terminal "
                     "(LINK0, LINK1, ... with several objects), e.g. /tmp/dualsweep0")
    out.add_argument("--port", metavar="PORT", help="a serial port or pyserial URL instead of a pty (object 0)")
    cli_errors.add_firmware_option(p)
    p.add_argument("--baud", type=cli_errors.positive_int,
                   help="the board's UART rate (overrides [board] baud) and --port's")
    p.add_argument("--duration", type=cli_errors.seconds, metavar="S",
                   help="stop after S emulated seconds (default: run until Ctrl-C)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Handler of `dualsweep emulate`."""
    try:
        rig = load_rig(path=args.config, preset=None if args.config else (args.preset or "paper"), seed=args.seed)
        if args.objects is not None:
            rig = with_object_count(rig, args.objects)
        changes = {key: value for key, value in (("baud", args.baud), ("firmware", args.firmware))
                   if value is not None}
        if changes:
            rig = with_board(rig, **changes)
        board_config = rig.board
    except (RigError, ConfigError) as exc:
        return cli_errors.fail("emulate", str(exc))
    try:
        chain = Chain.for_rig(rig, board_config)
    except (UnicornMissing, ImageError) as exc:  # --firmware arm without the engine, the toolchain or an image
        return cli_errors.fail("emulate", str(exc))
    boards = chain.boards
    ports: list = []
    try:
        if args.port:
            try:
                ports.append(BoardSerialPort(args.port, board_config.baud))
            except (*PORT_ERRORS, ValueError) as exc:
                raise CommandError(f"--port {args.port}: {exc}") from None
            print(f"object 0 -> {args.port} at {board_config.baud} baud")
            if len(boards) > 1:
                print(f"note: {len(boards)} objects; --port carries object 0 only (use --pty for one device "
                      "per object)")
        else:
            for i in range(len(boards)):
                link = args.pty if args.pty is None or len(boards) == 1 else f"{args.pty}{i}"
                try:
                    ports.append(PtyPort(link))
                except LinkError as exc:
                    raise CommandError(f"--pty {exc}") from None
                shown = f" (symlink {link})" if link else ""
                print(f"object {i} -> {ports[-1].path}{shown}")
        print(f"{rig.source}, seed {rig.seed}: {len(boards)} board(s) running in real time; Ctrl-C stops",
              flush=True)
        with StopFlag() as stop:
            emulated, pacer = _serve(chain, ports, args.duration, stop)
    except FirmwareFault as exc:  # the ARM image stopped its board, as a real one would hang
        return cli_errors.fail("emulate", f"a board stopped at {chain.now_ps / 1e12:.6f} s emulated; {exc}", code=1)
    finally:
        for port in ports:
            port.close()
    dropped = sum(p.dropped for p in ports)
    print(f"stopped after {emulated / 1e12:.1f} emulated s; {dropped} bytes dropped while no host was reading; "
          f"at most {pacer.max_lag_s * 1e3:.0f} ms behind real time, {pacer.lag_s * 1e3:.0f} ms at the end", flush=True)
    return 0


def _serve(chain: Chain, ports, duration_s, stop) -> tuple[int, RealTimePacer]:
    """Advance world and boards with the wall clock, moving bytes both ways; returns emulated ps and the pacer."""
    pacer = RealTimePacer()
    limit = None if duration_s is None else int(duration_s * 1e12)
    fds = {p.fileno(): i for i, p in enumerate(ports) if p.fileno() is not None}

    def commands(timeout_s: float) -> None:
        """Wait up to timeout_s for the host's bytes (returning as they come) and hand them to the boards."""
        # USB flow control: what the bridge cannot take stays in the kernel's buffer and the host's write
        # waits, so a flooding host costs no memory here (docs/firmware.md, "dualsweep emulate")
        room = [board.host_room(chain.now_ps) for board in chain.boards[:len(ports)]]
        if fds:
            readable = [fd for fd, i in fds.items() if room[i]]
            ready = [fds[fd] for fd in select.select(readable, [], [], timeout_s)[0]]
        else:
            time.sleep(timeout_s)
            ready = [i for i in range(len(ports)) if room[i]]
        for i in ready:
            data = ports[i].read(room[i])
            if data:
                chain.write(i, chain.now_ps, data)

    for until_ps in steps(chain, limit, STEP_PS, pacer, wait=commands, stop=stop):
        step = chain.advance(until_ps)
        # every board's packets, in the order they reach the host, each at its own time
        for arrival_ps, i, data in sorted((a, i, d) for i, packets in enumerate(step.packets[:len(ports)])
                                          for a, d in packets):
            pacer.wait_until(arrival_ps, commands)
            ports[i].write(data)
    return chain.now_ps, pacer
