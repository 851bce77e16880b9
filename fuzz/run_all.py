"""Run every fuzz target in turn for a bounded time and print, per target, the executions,
the seconds, the corpus size and the crashes (``make fuzz``).

``python fuzz/run_all.py [--time SECONDS] [target ...]``. Each target runs in its own process
(``python fuzz/<target>.py -max_total_time=SECONDS``) on ``fuzz/corpus/<target>/``; a crash
or a timeout leaves its input in ``fuzz/crashes/<target>-{crash,timeout,oom}-<sha1>`` and the
log in ``fuzz/crashes/<target>.log``. Exits 1 if a target crashed or timed out.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

FUZZ_DIR = Path(__file__).resolve().parent
TARGETS = (
    "mxt_packet",
    "rdt_record",
    "demonstration",
    "skill",
    "cell_file",
    "labelme",
    "model_sidecar",
)
#: libFuzzer options of every run: an input slower than 10 s or a process above 2 GiB is a bug.
OPTIONS = ("-timeout=10", "-rss_limit_mb=2048", "-print_final_stats=1")
#: Restarts of a target after a crash or a timeout, within its time.
RESTARTS = 5


def run(target: str, seconds: int) -> dict:
    """Fuzz `target` for `seconds`: its executions, seconds, corpus size and crash files.

    libFuzzer stops at the first crash or timeout; the target is started again on its corpus
    for the time left (at most `RESTARTS` times), so one finding does not end the run.
    """
    crashes = FUZZ_DIR / "crashes"
    crashes.mkdir(exist_ok=True)
    before = set(crashes.glob(f"{target}-*-*"))
    executions, logs, returncodes = 0, [], []
    start = time.monotonic()
    for _ in range(RESTARTS + 1):
        left = seconds - (time.monotonic() - start)
        if left < 1:
            break
        command = [
            sys.executable,
            str(FUZZ_DIR / f"{target}.py"),
            f"-max_total_time={int(left)}",
            f"-artifact_prefix={crashes}/{target}-",
            *OPTIONS,
        ]
        result = subprocess.run(command, capture_output=True, text=True, errors="replace")
        log = result.stdout + result.stderr
        logs.append(log)
        runs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log) or re.findall(
            r"^#(\d+)\s", log, re.MULTILINE
        )
        executions += int(runs[-1]) if runs else 0
        returncodes.append(result.returncode)
        if result.returncode == 0:
            break
    (crashes / f"{target}.log").write_text("\n".join(logs))
    return {
        "target": target,
        "executions": executions,
        "seconds": time.monotonic() - start,
        "corpus": sum(1 for _ in (FUZZ_DIR / "corpus" / target).iterdir()),
        "crashes": sorted(set(crashes.glob(f"{target}-*-*")) - before),
        "returncode": max(returncodes, key=abs),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=int, default=120, help="seconds per target")
    parser.add_argument("targets", nargs="*", help=f"of {', '.join(TARGETS)} (default: all)")
    options = parser.parse_args()
    unknown = sorted(set(options.targets) - set(TARGETS))
    if unknown:
        parser.error(f"no such target {', '.join(unknown)}; the targets are {', '.join(TARGETS)}")
    print(f"{'target':<15} {'executions':>11} {'seconds':>8} {'corpus':>7}  crashes")
    failed = False
    for target in options.targets or TARGETS:
        r = run(target, options.time)
        crashed = r["crashes"] or r["returncode"] != 0
        failed |= bool(crashed)
        shown = ", ".join(p.name for p in r["crashes"]) or (
            f"exit {r['returncode']} (see fuzz/crashes/{target}.log)" if crashed else "0"
        )
        print(
            f"{target:<15} {r['executions']:>11} {r['seconds']:>8.0f} {r['corpus']:>7}  {shown}",
            flush=True,
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
