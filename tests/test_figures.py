"""`rfemb figures`: every figure as PNG and PDF, the GIF and the report, whose comparison
table has every row; bad --out is a one-line error with exit status 2."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

pytest.importorskip("matplotlib")

from rfemb.cli import main  # noqa: E402

STEMS = (
    "fig08_planar_c5_joint4",
    "fig09_planar_c1_joint4",
    "fig10_planar_c1_tip",
    "fig12_spatial_joint6",
    "fig13_spatial_joint7",
    "sweep_planar_c1",
    "sweep_planar_c5",
)

ROWS = (
    "planar c = 1, Δt_b = 0.509 s: residual tip range (mm)",
    "planar c = 1, Δt_b = 0.469 s: residual tip range (mm)",
    "planar c = 1: tip range ratio 0.469 s / 0.509 s",
    "planar c = 1, Δt_b = 0.509 s / 0.469 s: tip range with SciPy Radau (mm)",
    "planar c = 1, Δt_b = 0.509 s: joint 4 residual range (mrad)",
    "planar c = 1, Δt_b = 0.469 s: joint 4 residual range (mrad)",
    "planar c = 1: joint 4 range ratio 0.469 s / 0.509 s",
    "planar c = 5, Δt_b = 0.507 s: residual tip range (mm)",
    "planar c = 5, Δt_b = 0.466 s: residual tip range (mm)",
    "planar c = 5, Δt_b = 0.507 s: joint 4 residual range (mrad)",
    "planar c = 5, Δt_b = 0.466 s: joint 4 residual range (mrad)",
    "planar c = 5: joint 4 range ratio 0.466 s / 0.507 s",
    "spatial c = 10, Δt_b = 2.0 s: joint 6 residual range (mrad)",
    "spatial c = 10, Δt_b = 2.0 s: joint 7 residual range (mrad)",
    "spatial c = 10, Δt_b = 2.0 s: residual tip range (mm)",
    "spatial c = 10, Δt_b = 1.9 s: joint 6 residual range (mrad)",
    "spatial c = 10, Δt_b = 1.9 s: joint 7 residual range (mrad)",
    "spatial c = 10, Δt_b = 1.9 s: residual tip range (mm)",
    "spatial c = 10: joint 6 range ratio 1.9 s / 2.0 s",
    "spatial c = 10: joint 7 range ratio 1.9 s / 2.0 s",
    "planar c = 1: rfemb optimal Δt_b near 0.509 s (s)",
    "planar c = 1: tip range (mm) at the optimum",
    "planar c = 1: reduction factor vs 0.509 s",
    "planar c = 5: rfemb optimal Δt_b near 0.507 s (s)",
    "planar c = 5: tip range (mm) at the optimum",
    "planar c = 5: reduction factor vs 0.507 s",
    "spatial c = 10, tip: rfemb optimal Δt_b near 2.0 s (s)",
    "spatial c = 10, tip: tip range (mm) at the optimum",
    "spatial c = 10, tip: reduction factor vs 2.0 s",
    "spatial c = 10, joint 6: rfemb optimal Δt_b near 2.0 s (s)",
    "spatial c = 10, joint 6: joint 6 range (mrad) at the optimum",
    "spatial c = 10, joint 6: reduction factor vs 2.0 s",
    "spatial c = 10, joint 7: rfemb optimal Δt_b near 2.0 s (s)",
    "spatial c = 10, joint 7: joint 7 range (mrad) at the optimum",
    "spatial c = 10, joint 7: reduction factor vs 2.0 s",
    "planar: first three frequencies f₁, f₂, f₃ (Hz)",
    "planar: first period T₁ (s)",
    "planar: modal multiples n·T₁ near 0.5 s (s)",
    "planar: f₁ implied by the paper's pair (Hz)",
    "planar: EI putting the c = 1 optimum at 0.509 s (N·m²)",
    "planar: EI putting the c = 5 optimum at 0.507 s (N·m²)",
    "planar: ρA for the c = 1 optimum at 0.509 s, k kept (kg/m)",
    "planar, that EI, c = 1: residual tip range at 0.509 s / 0.469 s (mm)",
    "planar, that EI, c = 1: tip range ratio 0.469 s / 0.509 s",
    "spatial: lowest frequencies (Hz)",
    "spatial: first period T₁ (s)",
)
"""Labels of the report's comparison table (the paper's numbers against rfemb's)."""


def run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One quick run into a directory the command creates; the report writer's arguments kept."""
    import rfemb.paper._figures as figures

    directory = tmp_path_factory.mktemp("figures") / "new" / "dir"
    calls = []
    original = figures.write_report

    def keep(*args, **kw):
        calls.append((args, kw))
        return original(*args, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(figures, "write_report", keep)
        status, out, err = run(["figures", "--out", str(directory), "--quick"])
    assert status == 0, err
    assert len(calls) == 1
    return directory, out, calls[0]


def table(report: str) -> dict[str, tuple[str, str]]:
    """Rows of the comparison table: label -> (paper, rfemb)."""
    lines = report.split("| quantity | paper | rfemb |", 1)[1].splitlines()[2:]
    rows = {}
    for line in lines:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 3, line
        rows[cells[0]] = (cells[1], cells[2])
    return rows


@pytest.mark.slow
def test_writes_every_file(quick_run):
    directory, out, _ = quick_run
    magic = {".png": b"\x89PNG", ".pdf": b"%PDF", ".gif": b"GIF8"}
    files = [directory / f"{stem}{ext}" for stem in STEMS for ext in (".png", ".pdf")]
    files.append(directory / "planar_motion.gif")
    for path in files:
        data = path.read_bytes()
        assert len(data) > 1000 and data.startswith(magic[path.suffix]), path
        assert str(path) in out  # listed on stdout
    report = directory / "report.md"
    assert report.stat().st_size > 1000 and str(report) in out


@pytest.mark.slow
def test_report_table_has_every_row(quick_run):
    directory, _, _ = quick_run
    text = (directory / "report.md").read_text(encoding="utf-8")
    rows = table(text)
    missing = [label for label in ROWS if label not in rows]
    assert not missing, missing
    for label in ROWS:
        paper, ours = rows[label]
        assert paper and ours, label
    # the paper's reported values and rfemb's (DESIGN §3: 5.05 mm and 1.75 mm at the printed data)
    assert rows[ROWS[0]][0] == "≈ 0.12" and rows[ROWS[1]][0] == "≈ 3" and rows[ROWS[2]][0] == "≈ 25"
    tip_a, tip_b = float(rows[ROWS[0]][1]), float(rows[ROWS[1]][1])
    assert tip_a == pytest.approx(5.049, rel=2e-3) and tip_b == pytest.approx(1.748, rel=2e-3)
    assert float(rows[ROWS[2]][1]) == pytest.approx(tip_b / tip_a, rel=5e-3)
    f = [float(x) for x in rows["planar: first three frequencies f₁, f₂, f₃ (Hz)"][1].split(",")]
    assert f == pytest.approx([12.587, 79.333, 223.24], rel=1e-4)
    assert float(rows["planar c = 1: rfemb optimal Δt_b near 0.509 s (s)"][1]) == pytest.approx(0.4767, abs=5e-4)
    for title in ("## Convergence in the discretisation", "## Classical versus modified RFE"):
        assert title in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) == len(STEMS) + 1  # every PNG and the GIF, relative to the report
    for link in links:
        assert (directory / link).is_file(), link


@pytest.mark.slow
def test_report_elsewhere_links_relative(quick_run, tmp_path):
    """A report written elsewhere (--report) links the images relative to its own directory."""
    from rfemb.paper import write_report

    _, _, (args, kw) = quick_run
    path = tmp_path / "docs" / "report.md"
    path.parent.mkdir()
    write_report(path, *args[1:], **kw)
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", path.read_text(encoding="utf-8"))
    assert links and all((path.parent / link).resolve().is_file() for link in links)
    assert all(link.startswith("../") for link in links)


@pytest.mark.parametrize(
    "make_bad",
    [
        lambda tmp: tmp / "a_file",  # exists and is a file
        lambda tmp: tmp / "a_file" / "sub",  # cannot be created: its parent is a file
    ],
)
def test_bad_out_is_one_line_error(tmp_path, make_bad):
    (tmp_path / "a_file").write_text("x")
    status, out, err = run(["figures", "--out", str(make_bad(tmp_path)), "--quick"])
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("rfemb: error: --out")


def test_bad_report_is_one_line_error(tmp_path):
    status, _, err = run(["figures", "--out", str(tmp_path), "--report", str(tmp_path / "no" / "r.md")])
    assert status == 2 and err.count("\n") == 1 and "--report" in err
