"""`rollerctl bench`: runs end to end and reports the documented JSON keys."""

from __future__ import annotations

import json

from rollerctl.commands.bench import benchmark, main


def test_benchmark_reports_every_figure():
    """A short run gives p50/p99 for every path and backend, the phases and the tick count."""
    result = benchmark(ticks=60, with_pink=True)
    assert result["ticks"] >= 60
    for key in ("tick_us", "baseline_qpsolvers_tick_us", "pink_us"):
        assert 0.0 < result[key]["p50"] <= result[key]["p99"]
    for backend in ("daqp", "proxsuite"):
        fig = result["per_backend"][backend]
        assert 0.0 < fig["solver_us"]["p50"] < fig["tick_us"]["p50"]  # the solve is in the tick
    phases = sum(v["p50"] for v in result["phases_us"].values())
    assert 0.0 < phases < result["tick_us"]["p99"]


def test_bench_json_output(capsys):
    """`rollerctl bench --json --ticks 30 --no-pink` prints one JSON object."""
    assert main(["--json", "--ticks", "30", "--no-pink"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {
        "solver_backend",
        "per_backend",
        "tick_us",
        "baseline_qpsolvers_tick_us",
        "pink_us",
        "solver_us",
        "phases_us",
        "ticks",
    }
