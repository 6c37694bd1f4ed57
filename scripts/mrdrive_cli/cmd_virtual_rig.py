"""`mrdrive virtual-rig`: the simulated plant behind a rig's DAQ, on loopback UDP."""
from __future__ import annotations

from mrdrive_cli import checks

HELP = ("the virtual rig: the plant in real time behind encoders, torque meters and "
        "coil currents, on the UDP link of docs/rig-protocol.md (loopback only; "
        "Ctrl-C stops it)")

PORT = checks.integer(0, 65535)
LINES = checks.integer(1, 1 << 20)
POSITIVE_S = checks.number(0.0, 10.0, lo_open=True, unit="s")


def add_arguments(parser) -> None:
    parser.add_argument("--rig", default="nominal",
                        help="bundled rig name (nominal, reverse) or a YAML path")
    parser.add_argument("--model", choices=("hybrid", "fem"), default="hybrid",
                        help="plant model (default hybrid)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind, a loopback address (default 127.0.0.1)")
    parser.add_argument("--port", type=PORT, default=47800,
                        help="UDP port, 0 for any free one (the start line names it; "
                        "default 47800)")
    parser.add_argument("--period", type=POSITIVE_S, default=1e-3,
                        help="acquisition period [s] (default 0.001)")
    src = "default: the rig file's sensing section, docs/sensing.md; an ideal rig: "
    parser.add_argument("--encoders", default=None,
                        help="comma-separated cross-sections (rig sensors) with a shaft "
                        f"encoder ({src}every sensor)")
    parser.add_argument("--lines", type=LINES, default=None,
                        help="lines per revolution of the shaft encoders (x4 counts; "
                        f"{src}2048)")
    parser.add_argument("--ring-lines", type=LINES, default=None, dest="ring_lines",
                        help=f"lines per revolution of the ring encoders ({src}2048)")
    parser.add_argument("--torque-meters", default=None, dest="torque_meters",
                        help="comma-separated couplings with a torque meter "
                        f"({src}coupling_1,coupling_2)")
    parser.add_argument("--torque-bandwidth", type=checks.number(0.0, lo_open=True,
                                                                 unit="Hz"),
                        default=None, dest="torque_bandwidth",
                        help=f"first-order bandwidth of the torque meters [Hz] ({src}1000)")
    parser.add_argument("--torque-noise", type=checks.number(0.0, unit="N m"),
                        default=None, dest="torque_noise",
                        help="white noise of the torque meters [N m, 1 sigma] "
                        f"({src}0.05)")
    parser.add_argument("--seed", type=checks.integer(0), default=None,
                        help=f"seed of the torque meters' noise ({src}0)")
    parser.add_argument("--i-max", type=checks.number(0.0, 100.0, lo_open=True, unit="A"),
                        default=2.0, dest="i_max",
                        help="largest coil current [A]: k_max there, k_min at 0 A "
                        "(default 2)")
    parser.add_argument("--watchdog", type=POSITIVE_S, default=0.05,
                        help="hardware watchdog [s]: no set-point for this long sets "
                        "the coil currents to 0 A (default 0.05)")
    parser.add_argument("--drop-burst", type=checks.integer(1, 1 << 20), default=50,
                        dest="drop_burst",
                        help="test hook: frames SIGUSR1 drops (default 50)")


def run(args) -> int:
    from mrdrive_driver.device.protocol import check_loopback
    from mrdrive_sim import virtual_rig as vr

    try:
        check_loopback(args.host)
    except ValueError as exc:
        raise checks.UsageError(f"--host: {exc}") from None
    rig = checks.load_rig(args.rig)
    def names(v):
        return None if v is None else tuple(m.strip() for m in v.split(",") if m.strip())

    meters = names(args.torque_meters)
    encoders = names(args.encoders)
    sensors = {s.name for s in rig.sensors}
    for e in encoders or ():
        if e not in sensors:
            raise checks.UsageError(f"--encoders: rig {rig.name} has no sensor {e!r} "
                                    f"(have: {', '.join(sorted(sensors))})")
    for m in meters or ():
        try:
            kind = rig.element(m).kind
        except KeyError:
            raise checks.UsageError(f"--torque-meters: rig {rig.name} has no element "
                                    f"{m!r}") from None
        if kind != "coupling":
            raise checks.UsageError(f"--torque-meters: {m!r} is a {kind}, not a coupling")
    config = vr.RigConfig(
        rig=args.rig, model=args.model, host=args.host, port=args.port,
        period_s=args.period, encoders=encoders, encoder_lines=args.lines,
        ring_encoder_lines=args.ring_lines,
        torque_meters=meters, torque_bandwidth_hz=args.torque_bandwidth,
        torque_noise_nm=args.torque_noise, seed=args.seed, i_max_a=args.i_max,
        watchdog_s=args.watchdog, drop_burst=args.drop_burst)
    try:
        return vr.run(config)
    except OSError as exc:
        raise checks.UsageError(f"cannot open udp {args.host}:{args.port}: "
                                f"{exc.strerror or exc}") from None
