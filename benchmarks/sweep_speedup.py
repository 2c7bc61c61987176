"""Time a 16-run drop-test sweep serially and on 2 local workers, then run it on a Dask LocalCluster (2 workers
on loopback) and check its table matches the local pool's; prints JSON.

Targets: parallel time ≤ 0.6 × serial time; Dask rows identical to the local rows for the same seeds.
Every variant writes into a fresh folder, so no run is kept from an earlier one. The load average is
printed too: on a shared 2-core machine, other work makes the 2-worker time meaningless.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def sweep(runfile: Path, out: Path, *options: str) -> tuple[float, dict]:
    """Wall time of one `quadcal sweep` process and its sweep.json."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "quadcal", "sweep", str(runfile), "--out", str(out), "--json", *options],
                   check=False, capture_output=True)
    elapsed = time.perf_counter() - start
    return elapsed, json.loads((out / "sweep.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("runfile", nargs="?", type=Path, default=REPO / "commands" / "drop_test_sweep.yaml")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster comparison")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        serial_s, serial = sweep(args.runfile, Path(tmp) / "serial", "--workers", "1")
        parallel_s, parallel = sweep(args.runfile, Path(tmp) / "parallel", "--workers", "2")
        result = {
            "runs": serial["runs"], "failed": serial["failed"], "serial_s": round(serial_s, 2),
            "two_workers_s": round(parallel_s, 2), "ratio": round(parallel_s / serial_s, 3), "ratio_target": 0.6,
            "local_rows_identical": serial["rows"] == parallel["rows"],
        }
        if not args.no_dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
                dask_s, remote = sweep(args.runfile, Path(tmp) / "dask", "--scheduler", cluster.scheduler_address)
            result.update({"dask_local_cluster_s": round(dask_s, 2),
                           "dask_rows_identical": remote["rows"] == parallel["rows"]})
    result["load_average_1min"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
