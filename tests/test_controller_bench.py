"""`rollerctl bench`: runs end to end and reports the documented JSON keys."""

from __future__ import annotations

import json

from rollerctl.bench import benchmark, main


def test_benchmark_reports_every_figure():
    """A short run gives p50/p99 for every path, the solver time and the tick count."""
    result = benchmark(ticks=60, with_pink=True)
    assert result["ticks"] >= 60
    for key in ("tick_us", "baseline_qpsolvers_tick_us", "pink_us"):
        assert 0.0 < result[key]["p50"] <= result[key]["p99"]
    assert result["solver_us"]["p50"] > 0.0
    # the solver is part of the tick
    assert result["solver_us"]["p50"] < result["tick_us"]["p50"]


def test_bench_json_output(capsys):
    """`rollerctl bench --json --ticks 30 --no-pink` prints one JSON object."""
    assert main(["--json", "--ticks", "30", "--no-pink"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"tick_us", "baseline_qpsolvers_tick_us", "pink_us", "solver_us", "ticks"}
