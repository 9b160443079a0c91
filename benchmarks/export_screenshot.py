"""The screenshot of docs/export.md: a run's `run.mcap` opened in the native Rerun viewer under
Xvfb on Mesa's software Vulkan (llvmpipe), as a person would see it (issue 28).

    python benchmarks/export_screenshot.py                   # writes docs/img/export_rerun.png
    python benchmarks/export_screenshot.py --out shot.png --start 30

Needs Rerun's command line (`pip install rerun-sdk`), Xvfb and Mesa's Vulkan drivers (Debian:
`apt-get install xvfb mesa-vulkan-drivers`; ImageMagick's `convert` to shrink the picture,
optional). Steps: `anisocov run obstacles` for 40 s, `anisocov export`, a copy of the log with
the messages from `--start` seconds on (the viewer's screenshot is taken as the file opens, at
its first instant), then `rerun --screenshot-to`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def trimmed(src: Path, dst: Path, start_ns: int) -> int:
    """Copy the MCAP log src to dst with only its messages at or after start_ns; how many."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    kept = 0
    with open(src, "rb") as f, open(dst, "wb") as g:
        reader, writer = make_reader(f), Writer(g)
        writer.start()
        summary = reader.get_summary()
        assert summary is not None
        schema = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channel = {
            cid: writer.register_channel(c.topic, c.message_encoding, schema[c.schema_id])
            for cid, c in summary.channels.items()
        }
        for _, ch, msg in reader.iter_messages(log_time_order=True):
            if msg.log_time >= start_ns:
                writer.add_message(channel[ch.id], msg.log_time, msg.data, msg.publish_time)
                kept += 1
        writer.finish()
    return kept


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img/export_rerun.png"))
    ap.add_argument("--start", type=float, default=30.0, help="first instant shown [s]")
    ap.add_argument("--display", default=":77", help="the Xvfb display to start")
    args = ap.parse_args()
    for tool in ("rerun", "Xvfb"):
        if shutil.which(tool) is None:
            sys.exit(f"export_screenshot: {tool} is not installed (see this script's docstring)")
    cli = [sys.executable, "-m", "anisocov.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "obstacles"
        subprocess.run([*cli, "run", "obstacles", "--set", "simulation.duration=40",
                        "--no-figures", "--quiet", "--out", str(run)], check=True)  # fmt: skip
        subprocess.run([*cli, "export", str(run)], check=True)
        late = Path(tmp) / "late.mcap"
        kept = trimmed(run / "run.mcap", late, round(args.start * 1e9))
        print(f"kept {kept} messages from t = {args.start:g} s on")
        shot = Path(tmp) / "shot.png"
        xvfb = subprocess.Popen(["Xvfb", args.display, "-screen", "0", "1600x1000x24"])
        try:
            time.sleep(2)
            env = {**os.environ, "DISPLAY": args.display, "WGPU_BACKEND": "vulkan",
                   "XDG_RUNTIME_DIR": tmp, "RERUN_ANALYTICS": "0"}  # fmt: skip
            subprocess.run(["rerun", "--window-size", "1400x900", "--screenshot-to", str(shot),
                            str(late)], env=env, check=True, timeout=300)  # fmt: skip
        finally:
            xvfb.terminate()
            xvfb.wait(timeout=10)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        if shutil.which("convert"):  # the viewer draws at 2x: half size, 256 colours
            subprocess.run(["convert", str(shot), "-resize", "1400x", "-strip", "-colors", "256",
                            f"PNG8:{args.out}"], check=True)  # fmt: skip
        else:
            shutil.copyfile(shot, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
