"""`quadcal sweep FILE`: a grid or Monte Carlo over a run file, each point a `quadcal run` in its own process."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from quadcal.cli.run import checked_sweep
from quadcal.errors import QuadcalError
from quadcal.record.progress import ProgressLine, SweepTally
from quadcal.runfile import load_runfile


@click.command("sweep")
@click.argument("file", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Runs at a time on this machine.")
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on this Dask cluster instead (pip install 'quadcal[cluster]'); workers share the files.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Sweep folder (default logs/sweep_<file>/); runs already complete there are kept, not rerun.")
@click.option("--json", "as_json", is_flag=True, help="Print sweep.json to stdout (progress to stderr).")
@click.option("--check", is_flag=True, help="Check every point (parameters, types, profile); run none.")
@click.pass_context
def sweep(ctx: click.Context, file: Path, workers: int, scheduler: str | None, out: Path | None,
          as_json: bool, check: bool) -> None:
    """Run every point of the file's sweep section; write sweep.csv, sweep.md and sweep.png. Exit 1 if a run failed."""
    from quadcal.record.sweep_table import build_table, plot_table, to_markdown, write_csv
    from quadcal.sweep import execute

    runfile = load_runfile(file)
    out_dir = out or Path("logs") / f"sweep_{file.stem}"
    spec, tasks = checked_sweep(runfile, ctx, out_dir, full=check)
    if check:
        click.echo(f"{file}: ok: sweep of {len(tasks)} runs")
        return
    results = {}
    progress, tally = ProgressLine(sys.stderr), SweepTally(len(tasks), workers)
    progress.phase(f"sweep: {len(tasks)} runs, {workers} at a time")
    for result in execute(tasks, workers, scheduler):
        results[result.name] = result
        tally.add(result.name, result.status, result.ran, result.error)
        if result.status != "ok":  # a failure shows at once, and stays on its own line on a terminal
            progress.phase(tally.line())
            progress.close()
        else:
            progress(tally)
    if tasks:
        progress.phase(tally.line())
    progress.close()
    table = build_table([(t.name, t.values) for t in tasks], results, spec.metrics)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = write_csv(table, out_dir / "sweep.csv")
    md_path = out_dir / "sweep.md"
    md_path.write_text(f"# Sweep of {file}\n\n" + to_markdown(table))
    png_path = plot_table(table, out_dir / "sweep.png")
    failed = [r for r in results.values() if r.status != "ok"]
    report = {"runfile": str(file), "out_dir": str(out_dir), "runs": len(tasks),
              "ran": sum(r.ran for r in results.values()), "kept": sum(not r.ran for r in results.values()),
              "failed": len(failed), "csv": str(csv_path), "md": str(md_path),
              "png": str(png_path) if png_path else None, "rows": table.rows}
    (out_dir / "sweep.json").write_text(json.dumps(report, indent=2) + "\n")
    if as_json:
        click.echo(json.dumps(report, indent=2))
    else:
        click.echo(to_markdown(table), nl=False)
        click.echo(f"{len(tasks)} runs ({report['ran']} ran, {report['kept']} kept from an earlier sweep), "
                   f"{len(failed)} failed; table: {md_path}")
    if failed:
        raise QuadcalError(f"{len(failed)} of {len(tasks)} runs failed (see {md_path})")
