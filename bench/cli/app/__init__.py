"""``svrbench app``: a local web app (standard-library HTTP server, no framework) to pick a dataset image or
upload one, segment the object (``alpha`` | ``background`` | ``onnx``), run a method with progress, view
the mesh in 3D (plotly's bundled JS), see its metrics when a GT exists, and browse run directories.

Binds 127.0.0.1 by default; uploads are type-checked (PNG/JPEG signature, decoded within the image
bounds) and size-limited (``--max-upload-mb``, default 8). Work files go to ``--work`` (default a temp folder).
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=7860, help="port (default 7860; 0 picks a free one)")
    p.add_argument("--dataset", default="synthetic", help="dataset to offer images from (default synthetic; 'none')")
    p.add_argument("--dataset-path", default=None, help="root of a folder/gso dataset")
    p.add_argument("--runs", default=None, metavar="DIR", help="a run directory, or a folder of them, to browse")
    p.add_argument("--work", default=None, metavar="DIR", help="uploads and job outputs (default: a temp folder)")
    p.add_argument("--max-upload-mb", type=float, default=8.0, help="largest accepted upload (MiB, default 8)")


def run(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    from svrbench.bench.cli.app.engine import Engine
    from svrbench.bench.cli.app.server import make_server
    from svrbench.bench.core.errors import InputError

    if not 0 <= args.port <= 65535:
        raise InputError("--port", f"must be between 0 and 65535, got {args.port}")
    if not 0 < args.max_upload_mb <= 256:
        raise InputError("--max-upload-mb", f"must be in (0, 256], got {args.max_upload_mb}")
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"svrbench app: warning: binding {args.host} exposes the app beyond this machine", file=sys.stderr)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="svrbench-app-"))
    engine = Engine(work, None if args.dataset == "none" else args.dataset, args.dataset_path,
                    Path(args.runs) if args.runs else None, int(args.max_upload_mb * (1 << 20)))
    srv = make_server(engine, args.host, args.port)
    host, port = srv.server_address[:2]
    print(f"svrbench app: http://{'127.0.0.1' if host in ('127.0.0.1', '0.0.0.0') else host}:{port}/ (Ctrl-C stops)",
          flush=True)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()
    return 0
