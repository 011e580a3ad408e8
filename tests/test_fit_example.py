"""examples/fit_with_saucd.py on a small mesh: the losses decrease and SAUCD of the fit improves."""
from __future__ import annotations

from helpers.scripts import ROOT, load_script

EXAMPLE = ROOT / "examples" / "fit_with_saucd.py"


def test_fit_example_runs_and_improves(capsys):
    example = load_script(EXAMPLE)
    results = example.main(["--faces", "600", "--steps", "40", "--lr", "2e-4", "--samples", "1500"])
    printed = capsys.readouterr().out
    assert "| saucd+chamfer |" in printed and "| chamfer |" in printed and "| noisy start |" in printed
    for run in ("chamfer", "saucd+chamfer"):
        assert results[run]["loss_end"] < results[run]["loss_start"], run
    assert results["saucd+chamfer"]["saucd_topology"] < 0.8 * results["noisy start"]["saucd_topology"]
    assert results["mesh"]["vertices"] == 302
