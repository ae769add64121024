"""Screenshot an episode's 3D page in headless Chromium: docs/viewer_page.png.

    .venv/bin/python benchmarks/viewer_page.py runs/demo/EPISODE.json [--out docs/viewer_page.png]

Writes the page with ``viewgrasp show``'s code, then opens it in Debian's Chromium
(``apt-get install chromium``) at 1400 x 900 and saves what it drew.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from viewgrasp.viz.report import write_episode_report

CHROMIUM = Path("/usr/bin/chromium")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episode", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/viewer_page.png"))
    args = parser.parse_args()
    if not CHROMIUM.exists():
        print(f"{CHROMIUM} is missing: apt-get install -y chromium", file=sys.stderr)
        return 2
    html, _ = write_episode_report(args.episode)
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            str(CHROMIUM),
            *("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run"),
            *("--disable-background-networking", "--disable-component-update", "--disable-sync"),
            "--enable-unsafe-swiftshader",
            f"--user-data-dir={profile}",
            "--window-size=1400,900",
            "--virtual-time-budget=5000",
            f"--screenshot={args.out.resolve()}",
            html.resolve().as_uri(),
        ]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    if run.returncode != 0 or not args.out.exists():
        print(run.stderr[-2000:], file=sys.stderr)
        return 1
    print(f"page of {args.episode} drawn to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
