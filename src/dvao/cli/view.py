"""``dvao view``: the interactive WebGL2 viewer with a TF editor and AO that follows TF edits."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS
    from dvao.viewer.protocol import AO_MODES

    p = subparsers.add_parser(
        "view",
        help="open the interactive web viewer (TF editor, AO that follows TF edits)",
        description="Start a local web server with the viewer and open it in the browser. Without "
        "VOLUME the built-in sample (bone_128x128x128.tif) opens.",
    )
    p.add_argument(
        "volume", nargs="?", metavar="VOLUME", help="volume file (default: built-in sample)"
    )
    p.add_argument("--tf", metavar="TF", help="initial transfer function file")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1; ::1 for IPv6; anything else is reachable by "
        "others, and every API call then needs the token printed in the address)",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the browser may use to reach the viewer (repeatable; IP addresses and "
        "localhost are always accepted off loopback, only 127.0.0.1/localhost/::1 on loopback)",
    )
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--no-browser", action="store_true", help="only print the address")
    p.add_argument(
        "--window",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="intensity window in data values (default: min-max of the volume)",
    )
    p.add_argument(
        "--open-root",
        metavar="FOLDER",
        help="let the browser open volumes by path below FOLDER (off by default)",
    )
    p.add_argument("--max-upload-mib", type=int, default=512, help="largest volume upload (MiB)")
    p.add_argument(
        "--model",
        default="default",
        help="DVAO model: default (the installed one) or a model folder, run or file",
    )
    p.add_argument(
        "--precision",
        default=DEFAULT_PRECISION,
        choices=PRECISIONS,
        help=PRECISION_HELP + " (learned AO)",
    )
    p.add_argument(
        "--ao-grid",
        type=int,
        default=256,
        help="longest axis of the AO grid, in voxels of about equal size in mm, never finer than "
        "the scan (default 256)",
    )
    p.add_argument(
        "--ao-preview",
        type=int,
        default=64,
        help="longest axis of the preview grid: where the AO grid is larger, each edit's AO is "
        "computed here first and replaced by the AO grid's (default 64; 0 = no preview)",
    )
    p.add_argument(
        "--ao-mode",
        choices=AO_MODES,
        default="auto",
        help="the AO mode the page starts in (default auto: the quality benchmark's pick, "
        "computed for the first TF without a click; none: AO off)",
    )
    p.add_argument(
        "--confidence",
        action="store_true",
        help="the learned AO also measures how far to trust itself (a second pass: about twice "
        "its time); the page says when it is not trusted, and auto then shows MC-64's AO",
    )
    p.add_argument("--device", default="cpu", help="where AO and DVAO run: cpu or cuda")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    import webbrowser
    from pathlib import Path

    from dvao.errors import DvaoError
    from dvao.viewer import server, session

    if not 0 <= args.port <= 65535:
        raise DvaoError(f"port must be 0…65535, got {args.port}")
    if args.max_upload_mib < 1 or args.ao_grid < 8:
        raise DvaoError("--max-upload-mib must be ≥ 1 and --ao-grid ≥ 8")
    if args.ao_preview != 0 and not 8 <= args.ao_preview:
        raise DvaoError("--ao-preview must be 0 (no preview) or ≥ 8")
    window = tuple(args.window) if args.window else None
    config = server.ServerConfig(
        host=args.host,
        port=args.port,
        open_root=Path(args.open_root) if args.open_root else None,
        max_upload=args.max_upload_mib << 20,
        allow_hosts=tuple(args.allow_host),
        session=session.SessionConfig(
            max_ao=args.ao_grid,
            preview_ao=args.ao_preview,
            window=window,
            model=args.model,
            precision=args.precision,
            device=args.device,
            start_mode=args.ao_mode,
            confidence=args.confidence,
        ),
    )
    if config.open_root is not None and not config.open_root.is_dir():
        raise DvaoError(f"--open-root {args.open_root} is not a folder")
    current = session.Session.open(args.volume, config.session)
    initial_tf = None
    if args.tf:
        from dvao.tf.formats import read_tf

        initial_tf = read_tf(args.tf)
    try:
        httpd = server.ViewerServer(current, config, initial_tf)
    except OSError as exc:
        current.close()
        raise DvaoError(
            f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}"
        ) from None
    if not httpd.guard.loopback:
        print(
            f"dvao: warning: listening on {args.host}: other machines can reach this viewer; "
            "every API call needs the token in the address below (keep it secret), and the "
            "browser must name this machine by an IP address or a name given with --allow-host",
            file=sys.stderr,
        )

    def interrupt(signum, frame):  # SIGTERM stops as cleanly as Ctrl-C
        raise KeyboardInterrupt

    # Both handlers explicitly, and before the address is printed (whoever reads it may signal at
    # once): a process started with SIGINT ignored (a parent that ignores it, e.g. some job
    # runners and process pools) would otherwise never stop on Ctrl-C.
    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        everywhere = args.host in ("0.0.0.0", "::")
        where = " (listening on every address: from another machine, use this one's)"
        print(
            f"dvao view: {current.name} at {httpd.url}{where if everywhere else ''}  (Ctrl-C stops)",
            flush=True,
        )
        if not args.no_browser:
            webbrowser.open(httpd.url)
        httpd.serve_forever()
    except KeyboardInterrupt:
        print("dvao view: stopped", file=sys.stderr)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        httpd.shutdown()
        httpd.server_close()
    return 0
