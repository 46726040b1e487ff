"""Runs every benchmark (``benchmarks/bench_*.py``), one after another, each in a process of its
own, saying which one runs and how long it took, and writes one JSON file with an entry per
benchmark (its JSON output, or the error it ended with): ``results/benchmarks-<time>.json``,
or the path given. `make bench` runs it."""

import json
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(out: Path) -> int:
    results, failed = {}, 0
    benchmarks = sorted(HERE.glob("bench_*.py"))
    for number, path in enumerate(benchmarks, start=1):
        name = path.stem.removeprefix("bench_")
        print(f"[{number}/{len(benchmarks)}] {name} ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                              cwd=HERE.parent)
        seconds = round(time.perf_counter() - start, 1)
        try:
            results[name] = {"wall_s": seconds, "result": json.loads(done.stdout)}
        except json.JSONDecodeError:
            failed += 1
            results[name] = {"wall_s": seconds, "error": done.stderr.strip()[-2000:]
                             or f"no JSON output (exit {done.returncode})"}
        state = "done" if "result" in results[name] else "FAILED"
        print(f"[{number}/{len(benchmarks)}] {name}: {state} in {seconds} s", file=sys.stderr,
              flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(out)
    return 1 if failed else 0


if __name__ == "__main__":
    default = Path("results") / f"benchmarks-{datetime.now():%Y%m%d-%H%M%S}.json"
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else default))
