"""Run a live session for the command line: views, stop rules, Ctrl-C, writing and sending.

Stops when ``--until`` is reached, at ``--timeout``, at the end of a
finite source (stdin, replay) or at Ctrl-C; then the calibration of what
was kept is written to ``-o`` if ``calibrate`` would write it, otherwise
the reasons are printed and nothing is written (exit status 2).
"""
from __future__ import annotations

import sys
import time

from ..errors import UserError
from . import sendback
from .session import Session, write_calibration
from .sources import parse_source

#: Redraws per second of the terminal view (sample-to-screen latency is at most about 1/REDRAW_HZ).
REDRAW_HZ = 20


def build_session(args, input_opts: dict) -> Session:
    conv = {k: v for k, v in input_opts.items()
            if k in ("accel_convention", "mag_units", "accel_units", "accel_axes", "mag_axes", "frame", "forward")}
    read_opts = {k: v for k, v in input_opts.items() if k in ("instance", "imu_topic", "mag_topic", "raw_mag")}
    serial = {"bytesize": args.bytesize, "parity": args.parity, "stopbits": args.stopbits, "rtscts": args.rtscts}
    if args.buffer < 30:
        raise UserError(f"--buffer {args.buffer}: keep at least 30 samples")
    source = parse_source(args.source, baud=args.baud, serial_settings=serial, read_options=read_opts)
    fit = {"model": args.model, "align": args.align, "field_strength": args.field,
           "inclination_deg": args.inclination}
    eo = {"conventions": conv, "fit_options": fit, "capacity": args.buffer, "target": args.until or "good"}
    return Session(source, eo, record=args.record, mag_scale=getattr(args, "mag_scale", None),
                   accel_scale=getattr(args, "accel_scale", None))


def run(args, input_opts: dict) -> int:
    session = build_session(args, input_opts)
    try:
        return _run(session, args)
    finally:
        session.close()


def _run(session, args) -> int:
    web = None
    say = lambda m: print(m, file=sys.stderr)   # noqa: E731
    if args.web is not None:
        from .web import WebView

        web = WebView(session, args.bind, args.web, output=args.output, allow_send=True,
                      autopilot=args.autopilot, target=args.until or "good")
        web.start()
        say(f"browser view: {web.url}" + (" (127.0.0.1 only; --bind ADDR to serve elsewhere)"
                                          if web.loopback else " (keep the token secret)"))
    session.start()
    say(f"live: reading {session.source.describe()}")
    reason = "interrupted"
    try:
        reason = _watch(session, args)
    except KeyboardInterrupt:
        reason = "interrupted (Ctrl-C)"
    finally:
        session.stop()
        if web is not None:
            web.stop()
    if session.error is not None:
        raise session.error
    st = session.final_status()
    h = session.health()
    say(f"stopped: {reason}; {h['samples']} samples received, {sum(h['skipped'].values())} lines skipped"
        + (f", {h['recorded']} recorded to {args.record}" if args.record else ""))
    if st is None:
        say("no samples: nothing to calibrate (check the source, the baud rate and the line format)")
        return 2
    for m in st.messages:
        say("note: " + m)
    if st.run is None:
        say("no calibration written: " + "; ".join(st.refused))
        return 2
    for line in st.calibration.quality.get("report_lines", []):
        print(line)
    if args.output:
        print(write_calibration(st, args.output))
    failed = False
    if args.send:
        for line in sendback.send(session.source, st.calibration, args.autopilot):
            print(line)
            failed |= line.startswith("error:")
    if args.until and not st.reached(args.until):
        say(f"the level {args.until} was not reached (expected heading error "
            f"{st.heading_error_deg:.2f} deg at 30 deg tilt)")
        return 1
    return 1 if failed else 0


def _watch(session, args) -> str:
    start = time.monotonic()
    live = None
    if not args.no_terminal and sys.stdout.isatty():
        from rich.live import Live

        from .terminal import render

        live = Live(refresh_per_second=REDRAW_HZ, transient=False, auto_refresh=False)
        live.start()
    last_line = 0.0
    reconnects = 0
    try:
        while True:
            time.sleep(1.0 / REDRAW_HZ)
            if session.source.reconnects != reconnects:
                reconnects = session.source.reconnects
                print(f"live: {session.source.spec}: reopened after the device went away "
                      f"({reconnects} time{'s' if reconnects > 1 else ''})", file=sys.stderr, flush=True)
            eng = session.engine
            st = eng.status if eng is not None else None
            if session.error is not None:
                return f"error: {session.error}"
            if live is not None and st is not None:
                live.update(render(st, session.health(), args.until or "good", live.console.width), refresh=True)
            elif st is not None and time.monotonic() - last_line > 2.0:
                last_line = time.monotonic()
                h = session.health()
                print(f"live: {h['samples']} samples ({h['rate_hz']:.0f}/s), {st.kept} kept, heading error "
                      f"{st.heading_error_deg:.2f} deg, gaps {st.motioncal.get('gaps', 100):.0f} %"
                      + (f"; next: {st.motions[0]['text']}" if st.motions else ""), file=sys.stderr)
            if args.until and st is not None and st.reached(args.until):
                return f"level {args.until} reached"
            if args.timeout is not None and time.monotonic() - start >= args.timeout:
                return f"--timeout {args.timeout:g} s"
            if session.source.finished and not session._thread.is_alive():
                # Let the refit thread see the last samples before the final refit.
                return "end of the stream"
    finally:
        if live is not None:
            live.stop()
