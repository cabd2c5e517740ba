"""User errors exit 2 with one line; bugs of ours exit 1 with a short traceback."""

import importlib

import numpy as np
import pytest
import typer

from motion4d._validate import check_int

cli_app = importlib.import_module("motion4d.cli.app")


@pytest.fixture
def probe_app(monkeypatch):
    probe = typer.Typer()

    @probe.command()
    def user(kind: str) -> None:
        if kind == "value":
            check_int(1, "frames", minimum=2)  # the library's own validation
        if kind == "missing":
            open("/nonexistent/motion4d/file.flo")
        if kind == "numpy":
            np.zeros((2, 2)) @ np.zeros((3, 3))  # ValueError raised inside numpy: a bug
        if kind == "type":
            len(None)  # TypeError from Python itself: a bug
        raise RuntimeError("unexpected state")

    @probe.command()
    def other() -> None:
        pass

    monkeypatch.setattr(cli_app, "app", probe)
    return probe


def test_library_value_error_is_a_user_error(probe_app, capsys):
    assert cli_app.run(["user", "value"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "error: frames must be >= 2; got 1"


def test_missing_file_is_a_user_error(probe_app, capsys):
    assert cli_app.run(["user", "missing"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["numpy", "type", "runtime"])
def test_foreign_exceptions_are_bugs(probe_app, capsys, kind):
    assert cli_app.run(["user", kind]) == 1
    err = capsys.readouterr().err
    assert "internal error" in err and "bug" in err
    assert "test_exit_codes.py" in err  # the traceback names where it happened
    assert len(err.strip().splitlines()) > 2
