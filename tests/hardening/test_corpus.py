"""Runs the malformed-input corpus (corpus.py, generated, 150+ cases).

Every case must meet its declared outcome, and every case also must:
- print no traceback (CLI), raise nothing but its ``LineStyleError`` (API), answer no 500 (studio);
- on error, give one line naming the file / prim / frame / option (a click usage error keeps
  click's ``Usage:`` preamble; its ``Error:`` line is the one line);
- write nothing outside its output folder and leave earlier outputs byte-identical (on error,
  nothing at all changes), and leave no temporary file behind.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from corpus import TINY, all_cases, stage_text
from faults import snapshot, temp_files
from linestyle.errors import LineStyleError

CASES = all_cases()
EARLIER = b"an earlier output that must survive every case"


def test_corpus_is_large_enough():
    assert len(CASES) >= 150
    assert {c.name.split("/")[0] for c in CASES} >= {
        "stage", "drawing", "svg", "code", "sidecar", "bundle", "cli", "studio",
    }  # fmt: skip


def _needle(case, folder: Path) -> str:
    return case.names(folder) if callable(case.names) else case.names


def _cli(case, folder: Path):
    from click.testing import CliRunner
    from linestyle.cli import main

    args = case.make(folder)
    before = snapshot(folder)
    result = CliRunner().invoke(main, [str(a) for a in args])
    return args, before, result


def _check_untouched(folder: Path, before: dict, error: bool) -> None:
    after = snapshot(folder)
    outside = {k: v for k, v in after.items() if not k.startswith("out/")}
    assert outside == {k: v for k, v in before.items() if not k.startswith("out/")}, (
        "a file outside the output folder was written"
    )
    assert after["out/earlier.bin"] == before["out/earlier.bin"]
    if error:
        assert {k: v for k, v in after.items() if not Path(k).name.startswith(".")} == {
            k: v for k, v in before.items() if not Path(k).name.startswith(".")
        }, "a failed case changed its output folder"
    assert temp_files(folder) == []


@pytest.mark.parametrize("case", [c for c in CASES if c.kind != "studio"], ids=lambda c: c.name)
def test_case(case, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "earlier.bin").write_bytes(EARLIER)
    (tmp_path / "inputs").mkdir()
    if case.kind == "cli":
        args, before, result = _cli(case, tmp_path)
        output = result.output + (result.stderr if result.stderr_bytes is not None else "")
        assert "Traceback" not in output
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            raise AssertionError(
                f"{case.name}: uncaught {result.exception!r}"
            ) from result.exception
        if case.expect == "ok":
            assert result.exit_code == 0, output
            case.verify(tmp_path, result.stdout)
        else:
            assert result.exit_code == 2, output
            lines = [ln for ln in result.stderr.splitlines() if ln.lower().startswith("error:")]
            assert len(lines) == 1, result.stderr
            assert _needle(case, tmp_path) in lines[0], lines[0]
        _check_untouched(tmp_path, before, case.expect != "ok")
        return
    call = case.make(tmp_path)
    before = snapshot(tmp_path)
    if case.expect == "ok":
        case.verify(tmp_path, call())
    else:
        with pytest.raises(case.error or LineStyleError) as exc:
            call()
        message = str(exc.value)
        assert "\n" not in message and _needle(case, tmp_path) in message, message
    _check_untouched(tmp_path, before, case.expect != "ok")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    pytest.importorskip("starlette")
    pytest.importorskip("multipart")
    import linestyle as ls
    from linestyle.studio.app import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient

    folder = tmp_path_factory.mktemp("studio")
    shot = folder / "shot.usda"
    shot.write_text(stage_text())
    app = create_app(ls.open_stage(shot), ls.load_model(TINY, threads=1), folder / "out",
                     token="t", port=8765, warm=False)  # fmt: skip
    client = TestClient(app, base_url="http://127.0.0.1:8765", raise_server_exceptions=False)
    client.headers.update({"X-LineStyle-Token": "t"})
    yield client, folder
    app.state.session.close()


@pytest.mark.parametrize("case", [c for c in CASES if c.kind == "studio"], ids=lambda c: c.name)
def test_studio_case(case, studio):
    client, folder = studio
    method, url, kwargs = case.make(folder)
    before = snapshot(folder)
    r = client.request(method, url, **kwargs)
    assert r.status_code == case.status, (r.status_code, r.text)
    error = r.json()["error"]
    assert isinstance(error, str) and error and "\n" not in error and "Traceback" not in error
    assert snapshot(folder) == before
