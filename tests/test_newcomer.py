"""A newcomer's first hour: the set-up commands are what CI runs, every import is declared,
user mistakes give one line and a non-zero exit, tables fit 80 columns, the HTML report renders
in a real browser."""

from __future__ import annotations

import argparse
import ast
import json
import re
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from mavid.cli import build_parser, main
from mavid.trials import write_trial

ROOT = Path(__file__).resolve().parents[1]
DEMO_TLOG = ROOT / "mavid-demo" / "payload-drop.tlog"


def one_line_error(capsys, argv: list[str], *needles: str) -> str:
    """Run `mavid argv` in-process: non-zero exit, exactly one line on stderr naming needles."""
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc != 0, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


# -- set-up ---------------------------------------------------------------------------------
def test_readme_test_command_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", readme, re.S)
    setup = [b.strip() for b in blocks[:2]]
    assert setup[0] == "pip install . && mavid demo"
    ci = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert setup[1] in ci, "'.ci/run' must run the README's test command exactly"
    # and .ci/run installs nothing else by hand
    others = [ln for ln in ci if ln and not ln.startswith("#") and ln != setup[1]]
    assert not any(re.search(r"\b(pip|apt-get|install)\b", ln) for ln in others), others


def _imports(folder: Path) -> set[str]:
    names = set()
    for f in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names.add(node.module.split(".")[0])
    local = {f.stem for f in folder.rglob("*.py")} | {"mavid", "sitl"}
    return names - set(sys.stdlib_module_names) - local


def _declared(*extras: str) -> set[str]:
    proj = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(proj["dependencies"])
    for e in extras:
        reqs += proj["optional-dependencies"][e]
    return {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower().replace("_", "-") for r in reqs}


def _distributions(module: str) -> set[str]:
    return {d.lower().replace("_", "-")
            for d in metadata.packages_distributions().get(module, [module])}


@pytest.mark.parametrize("folder, extras", [("mavid", ("dask", "parquet")),
                                            ("sitl", ()),
                                            ("tests", ("test", "dask", "parquet"))])
def test_every_import_is_declared(folder, extras):
    """Each third-party module that the code (or the tests) import comes from a declared
    distribution or from the distributions those pull in (fastcrc with pymavlink)."""
    declared = _declared(*extras)
    pulled = set(declared)
    for d in declared:
        try:
            pulled |= {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower().replace("_", "-")
                       for r in metadata.requires(d) or [] if "extra ==" not in r}
        except metadata.PackageNotFoundError:
            pass
    missing = {m for m in _imports(ROOT / folder) if not _distributions(m) & pulled}
    assert not missing, f"imported in {folder}/ but not declared: {sorted(missing)}"


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """Every (command path, parser) under parser, parser itself first."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


def test_every_help_page_renders():
    """`mavid … --help` at every level prints its page (a literal % in a command's HELP once
    crashed `mavid bench --help` with a traceback)."""
    pages = list(_parsers(build_parser()))
    assert {("bench",), ("bench", "frequency"), ("analyze",)} <= {p for p, _ in pages}
    for path, parser in pages:
        text = parser.format_help()
        assert text.startswith("usage: mavid"), path
        with pytest.raises(SystemExit) as exit_info:
            main([*path, "--help"])
        assert exit_info.value.code == 0, path


def test_serial_link_is_a_one_line_error(capsys):
    """pyserial is declared: a serial device that is not there is a clear error."""
    one_line_error(capsys, ["live", "/dev/mavid-no-such-tty", "--duration", "1"],
                   "/dev/mavid-no-such-tty")


# -- mistakes: one line each, non-zero exit -------------------------------------------------
def test_analyze_plot_in_missing_directory(capsys):
    one_line_error(capsys, ["analyze", str(DEMO_TLOG), "--plot", "/nonexistent/dir/x.png"],
                   "--plot", "/nonexistent/dir", "mkdir")


def test_analyze_html_is_a_directory(capsys, tmp_path):
    one_line_error(capsys, ["analyze", str(DEMO_TLOG), "--html", str(tmp_path)],
                   "--html", str(tmp_path), "is a directory")


@pytest.fixture
def batch_rows(tmp_path) -> Path:
    out = tmp_path / "res.jsonl"
    rows = [{"file": f"/l/{i}.tlog", "sysid": i % 4, "vehicle_type": 2, "channel": "roll",
             "phase": "all", "T": 0.25 + 0.001 * i, "zeta": 0.5, "k": 28.0,
             "trustworthy": True} for i in range(12)]
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return out


def test_fleet_report_html_in_missing_directory(capsys, batch_rows):
    one_line_error(capsys, ["fleet-report", str(batch_rows), "--html", "/nonexistent/x.html"],
                   "--html", "/nonexistent")


def test_fleet_report_table_has_no_none_or_nan(batch_rows, capsys):
    rows = batch_rows.read_text() + json.dumps({"file": "/l/x.bin", "sysid": None,
                                                "vehicle_type": None, "channel": "roll",
                                                "phase": "all", "T": 0.3, "zeta": 0.5,
                                                "k": 20.0, "trustworthy": True}) + "\n"
    batch_rows.write_text(rows)
    assert main(["fleet-report", str(batch_rows)]) == 0
    out = capsys.readouterr().out
    assert "None" not in out and "nan" not in out and "folder /l" in out
    order = [int(m) for m in re.findall(r"sysid (\d+)", out)]
    assert order == sorted(order)


def test_batch_scheduler_nonsense(capsys, batch_dir):
    one_line_error(capsys, ["batch", str(batch_dir), "--scheduler", "nonsense", "--out",
                            str(batch_dir / "o.jsonl")], "--scheduler nonsense", "tcp://")


@pytest.mark.parametrize("argv", [["demo"], ["sim"], ["bench", "table2"], ["bench", "wind"],
                                  ["bench", "detect"], ["bench", "detect_probe"],
                                  ["bench", "gusts"]])
def test_negative_seed(capsys, argv, tmp_path):
    one_line_error(capsys, [*argv, "--seed", "-1"], "--seed -1", ">= 0")


@pytest.mark.parametrize(("argv", "needle"), [
    (["bench", "gusts", "--inputs", "step,sine"], "--inputs"),
    (["bench", "gusts", "--rate", "0"], "--rate"),
    (["bench", "gusts", "--T", "0.8,0.2"], "--T"),
    (["bench", "gusts", "--delay", "0.1"], "--delay")])
def test_bench_gusts_variation_errors(capsys, argv, needle):
    one_line_error(capsys, argv, needle)


@pytest.mark.parametrize("argv", [["bench", "detect", "--flights", "0"],
                                  ["bench", "detect", "--jobs", "0"],
                                  ["bench", "detect_probe", "--flights", "0"],
                                  ["bench", "gusts", "--flights", "0"]])
def test_nothing_to_run_is_an_error(capsys, argv):
    """`--flights 0` once ran bench detect's 99 no-drop flights anyway."""
    one_line_error(capsys, argv, f"{argv[-2]} 0", ">= 1")


@pytest.fixture
def batch_dir(tmp_path) -> Path:
    """A folder with one short text trial (analyzed in well under a second)."""
    t = np.arange(0, 8, 0.01)
    from mavid.model import SecondOrder

    u = np.where((t % 4) < 2, 1.0, -1.0) * (t > 0.5)
    y = SecondOrder(0.4, 0.6, 1.0).simulate(u, 0.01)
    d = tmp_path / "logs"
    d.mkdir()
    write_trial(d / "trial.txt", t, y, u)
    return d


def test_batch_out_parquet_keeps_existing_files(capsys, batch_dir, tmp_path):
    (tmp_path / "X.jsonl").write_text("precious\n")
    (tmp_path / "X.csv").write_text("precious\n")
    one_line_error(capsys, ["batch", str(batch_dir), "--out", str(tmp_path / "X.parquet")],
                   "X.jsonl", "--resume", "--force")
    assert (tmp_path / "X.jsonl").read_text() == "precious\n"


def test_batch_out_unknown_suffix(capsys, batch_dir, tmp_path):
    one_line_error(capsys, ["batch", str(batch_dir), "--out", str(tmp_path / "x.txt")],
                   "x.txt", ".jsonl", ".parquet")
    assert not (tmp_path / "x.jsonl").exists()


def test_batch_out_missing_directory(capsys, batch_dir):
    one_line_error(capsys, ["batch", str(batch_dir), "--out", "/nonexistent/x.jsonl"],
                   "/nonexistent")
    assert not Path("/nonexistent").exists()


def test_batch_does_not_read_its_own_output(batch_dir):
    out = batch_dir / "res.jsonl"
    for extra in ([], ["--force"]):  # the second run finds res.csv of the first in DIR
        assert main(["batch", str(batch_dir), "--jobs", "1", "--out", str(out), *extra]) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert {r["file"] for r in rows} == {str(batch_dir / "trial.txt")}
    assert not any(r.get("error") for r in rows)


def test_identify_negative_delay_is_rejected(capsys, batch_dir):
    rc = main(["identify", str(batch_dir / "trial.txt"), "--delay", "-5"])
    out = capsys.readouterr()
    assert rc != 0 and "-5" in out.out + out.err and "below the smallest" in out.out + out.err


def test_paper_method_with_k_fixed_can_be_trustworthy(batch_dir, capsys):
    """k = 1 by design: a noise-free fit is not called untrustworthy for it."""
    assert main(["identify", "--method", "paper", "--json", str(batch_dir / "trial.txt")]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "k" in d["fixed"] and not any(w.startswith("k:") for w in d["warnings"])
    assert d["trustworthy"], d["warnings"]


# -- tables and the HTML report -------------------------------------------------------------
@pytest.fixture(scope="module")
def demo_report():
    from mavid.analysis import analyze_log

    return analyze_log(DEMO_TLOG)


def test_piped_output_honours_columns(capsys, monkeypatch):
    """`COLUMNS=80 mavid analyze log | less` lays the report out for 80 columns; without
    COLUMNS a pipe gets the wide layout."""
    widths = {}
    for columns in ("80", None):
        if columns is None:
            monkeypatch.delenv("COLUMNS", raising=False)
        else:
            monkeypatch.setenv("COLUMNS", columns)
        assert main(["analyze", str(DEMO_TLOG)]) == 0
        widths[columns] = max(len(ln.rstrip()) for ln in capsys.readouterr().out.splitlines())
    assert widths["80"] <= 80 < widths[None]


@pytest.mark.parametrize("width", [80, 100])
def test_analysis_table_legible_at(width, demo_report):
    from mavid.analysis_table import fit_table
    from mavid.drop.render import drop_table

    d = demo_report.to_dict()
    con = Console(width=width, record=True)
    con.print(fit_table(d))
    con.print(drop_table(d["drop"]))
    text = con.export_text()
    assert max(len(ln.rstrip()) for ln in text.splitlines()) <= width
    assert "…" not in text
    for c in d["channels"]:
        line = next(ln for ln in text.splitlines() if ln.startswith(c["name"] + " "))
        if "error" in c:
            assert "not" in line
            continue
        for key in ("T", "zeta"):
            assert format(c[key], "#.3g").rstrip(".") in line, (key, line)
        assert "ok" in line or "untrustworthy" in line


def test_html_report_in_chromium(demo_report, tmp_path):
    from mavid.html_report import analysis_html

    page = tmp_path / "report.html"
    page.write_text(analysis_html(demo_report), encoding="utf-8")
    text = page.read_text()
    assert "src='data:image/png;base64," in text
    # self-contained: no external reference once the embedded images are taken out (base64
    # payloads may spell "http" by chance)
    bare = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", text)
    assert not re.search(r"(src|href)\s*=\s*['\"]?(https?:)?//|url\(\s*['\"]?https?:", bare)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (scripts/install-test-tools.sh installs it)")
    res = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                          "--dump-dom", page.as_uri()], capture_output=True, text=True,
                         timeout=120)
    dom = res.stdout
    assert res.returncode == 0 and "</html>" in dom, res.stderr[-500:]
    drop = re.search(r"<table id=\"drop\">(.*?)</table>", dom, re.S)
    assert drop, "the payload-drop table is not on the rendered page"
    for c in demo_report.sections["drop"]["channels"]:
        assert f"<td>{c['name']}</td>" in drop.group(1)
    assert dom.count("<img") >= 2  # channel figure and drop figure


def test_a_parameter_at_its_bound_reads_zero():
    """A real log's climb_rate fit put zeta at its bound: the table said 7.90e-45."""
    from mavid.console import num

    assert num(7.9e-45) == num(-3e-20) == num(0.0) == "0.00"
    assert num(1.5e-6) == "1.50e-06"
